// kinetrace — the one parallel primitive: a loop over fixed chunks of an index range.
//
// Every stage that runs in parallel uses ParallelFor. The range [0, n) is cut into chunks of
// `chunk` indices whose bounds depend only on n and chunk, never on the thread count, so a body
// that writes its results per index gives the same output for any `threads`.
#pragma once

#include <functional>

namespace kt {

// The worker count for a `threads` option: 0 = every hardware thread (at least 1), else the
// value itself. Throws Error::Usage for a negative value.
int ResolveThreads(int threads);

struct ParallelForOptions {
  // Worker threads: 0 = all cores (ResolveThreads). At most one thread per chunk is started.
  int threads = 0;
  // Indices per chunk, ≥ 1.
  long chunk = 1;
  // Optional: called on the calling thread about every `poll_ms` while workers run (progress
  // reports), and once more after they finished. With it set the calling thread only polls and
  // `threads` workers are started; without it the calling thread is one of the workers.
  std::function<void()> poll;
  int poll_ms = 100;
  // false: the body never runs on the calling thread, only on new threads, even with one worker
  // (for bodies whose results could depend on per-thread state the caller left behind, such
  // as the floating-point state of codec libraries after decoding video).
  bool use_calling_thread = true;
};

// Runs body(begin, end) for every chunk [k·chunk, min(n, (k+1)·chunk)) of [0, n), chunks taken
// in increasing order by the workers. With one worker (or one chunk), no poll and
// use_calling_thread everything runs on the calling thread, in order. When a body throws, no
// further chunks are started; once all workers stopped, the exception of the lowest-numbered
// failing chunk is rethrown (so which error surfaces does not depend on the thread count). n ≤ 0
// runs nothing. Throws Error::Usage for chunk < 1 or threads < 0.
void ParallelFor(long n, const ParallelForOptions& options,
                 const std::function<void(long begin, long end)>& body);

// Shorthand: chunks of `chunk` indices on `threads` workers (0 = all cores).
inline void ParallelFor(long n, int threads, long chunk,
                        const std::function<void(long begin, long end)>& body) {
  ParallelForOptions o;
  o.threads = threads;
  o.chunk = chunk;
  ParallelFor(n, o, body);
}

}  // namespace kt
