#include "decode_errors.h"

#include <sys/syscall.h>
#include <unistd.h>

#include <atomic>
#include <cstdarg>
#include <cstdlib>
#include <filesystem>
#include <mutex>
#include <set>
#include <string>

extern "C" {
#include <libavcodec/avcodec.h>
#include <libavutil/log.h>
}

namespace kt::vision::internal {
namespace {

constexpr int kSlots = 256;
constexpr int kThreads = 1024;

std::atomic<bool> g_slot_used[kSlots];
std::atomic<int> g_errors[kSlots];
// Decoder threads: thread id → slot (tid 0: free entry).
std::atomic<long> g_thread_id[kThreads];
std::atomic<int> g_thread_slot[kThreads];
thread_local int t_slot = -1;
thread_local EncodeScope* t_encode = nullptr;
std::mutex g_open_mutex;

long ThreadId() { return static_cast<long>(::syscall(SYS_gettid)); }

std::set<long> ProcessThreads() {
  std::set<long> ids;
  std::error_code ec;
  for (std::filesystem::directory_iterator it("/proc/self/task", ec), end; !ec && it != end;
       it.increment(ec)) {
    ids.insert(std::strtol(it->path().filename().c_str(), nullptr, 10));
  }
  return ids;
}

int SlotOfThread(long tid) {
  for (int i = 0; i < kThreads; ++i) {
    if (g_thread_id[i].load(std::memory_order_acquire) == tid) {
      return g_thread_slot[i].load(std::memory_order_acquire);
    }
  }
  return -1;
}

void RememberThread(long tid, int slot) {
  for (int i = 0; i < kThreads; ++i) {
    long expected = 0;
    if (g_thread_id[i].compare_exchange_strong(expected, -1)) {
      g_thread_slot[i].store(slot, std::memory_order_release);
      g_thread_id[i].store(tid, std::memory_order_release);
      return;
    }
  }
}

void ForgetThreadsOf(int slot) {
  for (int i = 0; i < kThreads; ++i) {
    if (g_thread_id[i].load() > 0 && g_thread_slot[i].load() == slot) g_thread_id[i].store(0);
  }
}

// Whether `context` (the object a message is logged for) is an encoder's codec context.
bool IsEncoderContext(void* context) {
  if (context == nullptr || *static_cast<const AVClass* const*>(context) != avcodec_get_class()) {
    return false;
  }
  const AVCodec* codec = static_cast<const AVCodecContext*>(context)->codec;
  return codec != nullptr && av_codec_is_encoder(codec);
}

extern "C" void CountDecodeErrors(void* context, int level, const char* format, va_list args) {
  if (t_encode != nullptr || IsEncoderContext(context)) {
    if (t_encode != nullptr && level <= AV_LOG_ERROR) {
      char line[1024];
      int print_prefix = 1;
      av_log_format_line2(context, level, format, args, line, sizeof line, &print_prefix);
      std::string message(line);
      while (!message.empty() && (message.back() == '\n' || message.back() == ' ')) {
        message.pop_back();
      }
      t_encode->SetLastError(std::move(message));
    }
    return;
  }
  if (level <= AV_LOG_ERROR) {
    const int slot = t_slot >= 0 ? t_slot : SlotOfThread(ThreadId());
    if (slot >= 0) {
      g_errors[slot].fetch_add(1, std::memory_order_relaxed);
      return;
    }
  }
  av_log_default_callback(context, level, format, args);
}

void InstallCallback() {
  static std::once_flag once;
  std::call_once(once, [] { av_log_set_callback(CountDecodeErrors); });
}

}  // namespace

int AcquireDecodeErrorSlot() {
  InstallCallback();
  for (int i = 0; i < kSlots; ++i) {
    bool expected = false;
    if (g_slot_used[i].compare_exchange_strong(expected, true)) {
      g_errors[i].store(0);
      return i;
    }
  }
  return -1;
}

void ReleaseDecodeErrorSlot(int slot) {
  if (slot < 0 || slot >= kSlots) return;
  ForgetThreadsOf(slot);
  g_slot_used[slot].store(false);
}

int DecodeErrors(int slot) {
  return slot < 0 || slot >= kSlots ? 0 : g_errors[slot].load(std::memory_order_relaxed);
}

bool OpenAttributed(int slot, const std::function<bool()>& open) {
  const DecodeAttribution here(slot);
  if (slot < 0) return open();
  const std::lock_guard<std::mutex> lock(g_open_mutex);
  ForgetThreadsOf(slot);  // the threads of an earlier open have ended
  const std::set<long> before = ProcessThreads();
  const bool ok = open();
  for (long tid : ProcessThreads()) {
    if (!before.count(tid)) RememberThread(tid, slot);
  }
  return ok;
}

DecodeAttribution::DecodeAttribution(int slot) : previous_(t_slot) { t_slot = slot; }
DecodeAttribution::~DecodeAttribution() { t_slot = previous_; }

EncodeScope::EncodeScope() : previous_(t_encode) {
  InstallCallback();
  t_encode = this;
}
EncodeScope::~EncodeScope() { t_encode = previous_; }

}  // namespace kt::vision::internal
