#pragma once
// A persistent pool of worker threads shared by the kernels of the core.
#include <functional>

namespace hsr {

// Runs task(0) .. task(n - 1), task 0 on the calling thread and the others on the process's
// persistent workers, and returns when all are done. Workers are started on first use (at
// most n - 1 more than already exist, up to 255) and live until the process exits, so a call
// costs a wake-up instead of a thread start. A caller whose tasks are still queued runs them
// itself, so concurrent callers (or a pool busy with another caller's work) never deadlock
// and never wait for an idle core; after fork() the child starts a fresh pool.
// A task must not throw.
void parallel_for(int n, const std::function<void(int)>& task);

}  // namespace hsr
