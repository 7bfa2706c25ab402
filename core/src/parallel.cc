#include "kinetrace/core/parallel.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <exception>
#include <mutex>
#include <thread>
#include <vector>

#include "kinetrace/core/error.h"

namespace kt {

int ResolveThreads(int threads) {
  if (threads < 0) throw Error::Usage("threads must be >= 0 (0 = all cores)");
  if (threads > 0) return threads;
  return std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
}

void ParallelFor(long n, const ParallelForOptions& options,
                 const std::function<void(long begin, long end)>& body) {
  if (options.chunk < 1) throw Error::Usage("ParallelFor: chunk must be >= 1");
  const int threads = ResolveThreads(options.threads);
  if (n <= 0) {
    if (options.poll) options.poll();
    return;
  }
  const long chunk = options.chunk;
  const long chunks = (n + chunk - 1) / chunk;
  auto run_chunk = [&](long k) { body(k * chunk, std::min(n, (k + 1) * chunk)); };

  const bool caller_works = options.use_calling_thread && !options.poll;
  if (caller_works && (threads == 1 || chunks == 1)) {
    for (long k = 0; k < chunks; ++k) run_chunk(k);
    return;
  }

  // Chunks below the lowest failure so far still run, so the error rethrown is that of the
  // lowest failing chunk whatever the thread count.
  std::atomic<long> next{0};
  std::atomic<long> failed_chunk{chunks};
  std::mutex mutex;
  std::condition_variable done_cv;
  std::exception_ptr error;
  int running = 0;

  auto work = [&]() {
    for (long k = next++; k < chunks && k < failed_chunk.load(); k = next++) {
      try {
        run_chunk(k);
      } catch (...) {
        std::lock_guard<std::mutex> lock(mutex);
        if (k < failed_chunk.load()) {
          failed_chunk = k;
          error = std::current_exception();
        }
      }
    }
    std::lock_guard<std::mutex> lock(mutex);
    --running;
    done_cv.notify_all();
  };

  const int workers = static_cast<int>(std::min<long>(threads, chunks));
  const int spawned = caller_works ? workers - 1 : workers;
  std::vector<std::thread> pool;
  pool.reserve(spawned);
  running = spawned;
  for (int i = 0; i < spawned; ++i) pool.emplace_back(work);
  if (caller_works) {
    {
      std::lock_guard<std::mutex> lock(mutex);
      ++running;
    }
    work();
  } else {
    std::unique_lock<std::mutex> lock(mutex);
    while (running > 0) {
      done_cv.wait_for(lock, std::chrono::milliseconds(std::max(1, options.poll_ms)));
      if (running == 0 || !options.poll) continue;
      lock.unlock();
      options.poll();
      lock.lock();
    }
  }
  for (std::thread& t : pool) t.join();
  if (error) std::rethrow_exception(error);
  if (options.poll) options.poll();
}

}  // namespace kt
