// Attribution of FFmpeg's decoding errors to the FrameReader whose video produced them. FFmpeg
// reports damage (corrupt slices, bad NAL units, missing references) only through its log, and
// OpenCV hides the decoder: a log callback counts the messages at error level per reader. A
// message is the reader's when it is logged in a thread that is reading its frames (see
// DecodeAttribution) or in a decoder thread created while the reader opened its video (see
// OpenAttributed). Messages no reader can be given are printed as FFmpeg prints them.
// Encoding (see EncodeScope) is never counted: its messages are dropped, errors kept for the
// encoder's own error message.
#pragma once

#include <functional>
#include <string>

namespace kt::vision::internal {

// A counter slot for one reader (−1 when all 256 are taken: its errors are then not counted).
int AcquireDecodeErrorSlot();
// Frees the slot and forgets its decoder threads (−1: nothing).
void ReleaseDecodeErrorSlot(int slot);
// The errors counted for `slot` so far (0 for −1).
int DecodeErrors(int slot);

// Runs `open` (opening a video) with the threads it creates attributed to `slot`. Opens are
// serialised so that the threads created meanwhile are this open's.
bool OpenAttributed(int slot, const std::function<bool()>& open);

// Attributes the errors logged in the calling thread to `slot` while alive.
class DecodeAttribution {
 public:
  explicit DecodeAttribution(int slot);
  ~DecodeAttribution();
  DecodeAttribution(const DecodeAttribution&) = delete;
  DecodeAttribution& operator=(const DecodeAttribution&) = delete;

 private:
  int previous_;
};

// Marks the calling thread as encoding while alive (and installs the log callback): FFmpeg's
// messages logged in it, and any message of an encoder's codec context in whatever thread, are
// an encoder's or a muxer's, never counted as decoding errors nor printed. The last message at
// error level or worse logged in this thread is kept (last_error()) for the caller's kt::Error.
class EncodeScope {
 public:
  EncodeScope();
  ~EncodeScope();
  EncodeScope(const EncodeScope&) = delete;
  EncodeScope& operator=(const EncodeScope&) = delete;

  // "" when none was logged.
  const std::string& last_error() const { return last_error_; }
  void SetLastError(std::string message) { last_error_ = std::move(message); }

 private:
  EncodeScope* previous_;
  std::string last_error_;
};

}  // namespace kt::vision::internal
