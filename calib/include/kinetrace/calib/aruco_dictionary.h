// OpenCV's predefined ArUco dictionaries by name.
#pragma once

#include <string>

namespace kt::calib {

// The cv::aruco::PREDEFINED_DICTIONARY_NAME value (as an int, so that this header needs no
// OpenCV) of a dictionary name such as "DICT_6X6_250" or "DICT_ARUCO_ORIGINAL". Throws kt::Error
// (kBadInput) for an unknown name.
int ArucoDictionaryId(const std::string& name);

}  // namespace kt::calib
