#include "kinetrace/core/io/csv_table.h"

#include <gtest/gtest.h>

#include <cmath>

#include "kinetrace/core/error.h"
#include "test_support.h"

namespace kt {
namespace {

TEST(CsvTable, ParsesHeaderRowsAndMissingCells) {
  const Table t = ParseCsvTable("t, \"knee, right\" ,hip\r\n0,1.5,2\n\n0.01,,-3e-2\n", "a.csv");
  ASSERT_EQ(t.column_labels.size(), 3u);
  EXPECT_EQ(t.column_labels[1], "knee, right");
  ASSERT_EQ(t.num_rows(), 2u);
  EXPECT_DOUBLE_EQ(t.values(1, 0), 0.01);
  EXPECT_TRUE(std::isnan(t.values(1, 1)));
  EXPECT_DOUBLE_EQ(t.values(1, 2), -0.03);
}

TEST(CsvTable, DetectsSemicolonAndTab) {
  EXPECT_DOUBLE_EQ(ParseCsvTable("a;b\n1;2\n", "x").values(0, 1), 2.0);
  EXPECT_DOUBLE_EQ(ParseCsvTable("a\tb\n1\t2\n", "x").values(0, 1), 2.0);
}

TEST(CsvTable, RoundTripIsExactToFifteenDigits) {
  Table t;
  t.column_labels = {"t", "x\"q", "y"};
  t.values.resize(3, 3);
  t.values << 0.0, 1.0 / 3.0, NAN, 0.1, -2.5e-7, 4.0, 0.2, 1e6, 5.5;
  const Table back = ParseCsvTable(SerializeCsvTable(t), "rt.csv");
  ASSERT_EQ(back.column_labels, t.column_labels);
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) {
      if (std::isnan(t.values(r, c))) {
        EXPECT_TRUE(std::isnan(back.values(r, c)));
      } else {
        EXPECT_NEAR(back.values(r, c), t.values(r, c), 1e-14 * std::abs(t.values(r, c)));
      }
    }
  }
}

TEST(CsvTable, MalformedInputNamesFileAndLine) {
  struct Case {
    const char* text;
    const char* what;
  };
  const Case cases[] = {{"", "empty"},
                        {"\n\n", "empty"},
                        {"a,b\n1,2,3\n", "3 cells"},
                        {"a,b\n1\n", "1 cells"},
                        {"a,b\n1,x\n", "not a number"},
                        {"a,,b\n1,2,3\n", "empty column"},
                        {"a,a\n1,2\n", "duplicate"}};
  for (const Case& c : cases) {
    try {
      ParseCsvTable(c.text, "bad.csv");
      ADD_FAILURE() << "no error for " << c.text;
    } catch (const Error& e) {
      EXPECT_EQ(e.kind(), Error::Kind::kBadInput);
      EXPECT_EQ(e.file(), "bad.csv");
      EXPECT_NE(std::string(e.what()).find(c.what), std::string::npos) << e.what();
    }
  }
}

TEST(CsvTable, WriteIsAtomicAndReadable) {
  testing::TempDir dir;
  Table t;
  t.column_labels = {"t", "s"};
  t.values.resize(2, 2);
  t.values << 0, 1, 1, 2;
  WriteCsvTable(dir.file("s.csv"), t);
  EXPECT_DOUBLE_EQ(ReadCsvTable(dir.file("s.csv")).values(1, 1), 2.0);
  EXPECT_THROW(ReadCsvTable(dir.file("missing.csv")), Error);
}

// Labels holding another delimiter the reader could detect, quotes or edge blanks come back.
TEST(CsvTable, LabelsWithDelimitersQuotesAndBlanksRoundTrip) {
  Table t;
  t.column_labels = {"\xEF\xBB\xBFt;x", "a\tb", " c ", "d\"e,f"};
  t.values = Eigen::MatrixXd::Constant(1, 4, 1.5);
  const Table back = ParseCsvTable(SerializeCsvTable(t), "r.csv");
  EXPECT_EQ(back.column_labels, t.column_labels);
  // A delimiter inside a quoted header cell is not the file's delimiter.
  const Table q = ParseCsvTable("\"a,b\";c\n1;2\n", "q.csv");
  ASSERT_EQ(q.column_labels.size(), 2u);
  EXPECT_EQ(q.column_labels[0], "a,b");
}

// A one-column table's missing value is not written as a blank line (which would be skipped).
TEST(CsvTable, OneColumnMissingValuesKeepTheirRows) {
  Table t;
  t.column_labels = {"x"};
  t.values.resize(3, 1);
  t.values << 1.0, std::nan(""), 3.0;
  const Table back = ParseCsvTable(SerializeCsvTable(t), "one.csv");
  ASSERT_EQ(back.num_rows(), 3u);
  EXPECT_TRUE(std::isnan(back.values(1, 0)));
  EXPECT_EQ(back.values(2, 0), 3.0);
}

}  // namespace
}  // namespace kt
