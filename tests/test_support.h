// Helpers shared by the test suites.
#pragma once

#include <gtest/gtest.h>

#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <string>

#include "kinetrace/core/error.h"

namespace kt::testing {

// Absolute path of a file under ../shared/data (the reference data beside the project).
inline std::string SharedData(const std::string& relative) {
  const char* env = std::getenv("KT_SHARED_DATA_DIR");
  const std::string root = env && *env ? env : KT_SHARED_DATA_DIR;
  return (std::filesystem::path(root) / relative).string();
}

// A fresh, empty folder for one test, removed at destruction.
class TempDir {
 public:
  TempDir() {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    std::string name = info ? std::string(info->test_suite_name()) + "." + info->name() : "kt";
    for (char& c : name) {
      if (c == '/') c = '_';
    }
    path_ = std::filesystem::temp_directory_path() /
            ("kinetrace-test-" + name + "-" +
             std::to_string(::testing::UnitTest::GetInstance()->random_seed()) + "-" +
             std::to_string(reinterpret_cast<std::uintptr_t>(this)));
    std::filesystem::remove_all(path_);
    std::filesystem::create_directories(path_);
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;

  const std::filesystem::path& path() const { return path_; }
  std::string file(const std::string& name) const { return (path_ / name).string(); }

 private:
  std::filesystem::path path_;
};

// The message of the kt::Error that `f` throws, after checking its kind; "" and a test failure
// when `f` throws none.
template <typename F>
std::string ErrorMessage(F&& f, kt::Error::Kind kind) {
  try {
    f();
  } catch (const kt::Error& e) {
    EXPECT_EQ(e.kind(), kind) << e.what();
    return e.what();
  }
  ADD_FAILURE() << "no kt::Error thrown";
  return "";
}

}  // namespace kt::testing
