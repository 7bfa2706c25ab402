# kinetrace::vision — camera footage (frame reading and writing) and AprilTag marker detection:
# the libapriltag wrapper, full-resolution corner refinement, the whole-pattern template fit, the
# frame-to-frame tracker and the family table. Depends on kinetrace::core, Eigen, OpenCV (image
# and video I/O) and libapriltag.
kt_add_library(vision)
target_link_libraries(kt_vision PUBLIC kinetrace::core Eigen3::Eigen Threads::Threads
  PRIVATE opencv_core opencv_imgproc opencv_imgcodecs opencv_videoio apriltag::apriltag
  $<BUILD_INTERFACE:kt_warnings>)
# libavutil: the log callback that counts FFmpeg's decoding errors per video (OpenCV decodes
# through FFmpeg but reports no decoding error).
# Linked by name (libavutil-dev), so that consumers of the installed static library link it too.
target_link_libraries(kt_vision PRIVATE avutil)
# libavcodec, libavformat: H.264 / H.265 footage at a chosen bitrate through libx264 / libx265
# (OpenCV's writer cannot set one). Linked by name (libavcodec-dev, libavformat-dev) likewise.
target_link_libraries(kt_vision PRIVATE avformat avcodec)

# The whole-pattern tag fit's inner loops take square roots of non-negative values lane by lane:
# without errno (never read) the compiler can use vector square roots there. Results unchanged.
if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
  set_source_files_properties(src/tag_template_refine.cc PROPERTIES COMPILE_OPTIONS -fno-math-errno)
endif()
