#include "hsr/thread_pool.hpp"

#include <unistd.h>

#include <algorithm>
#include <condition_variable>
#include <deque>
#include <mutex>
#include <thread>
#include <vector>

namespace hsr {
namespace {

constexpr int kMaxWorkers = 255;

// One call of parallel_for: its tasks, the next one to hand out and how many have finished.
struct Job {
  const std::function<void(int)>* task = nullptr;
  int n = 0;
  int next = 1;  // task 0 runs on the caller
  int done = 1;
  std::condition_variable finished;
};

class Pool {
 public:
  // Workers block on `wake` for a job with tasks left; detached so that process exit never
  // waits for them (they hold no resources beyond the pool, which is never destroyed).
  void run(int n, const std::function<void(int)>& task) {
    Job job;
    job.task = &task;
    job.n = n;
    {
      std::lock_guard<std::mutex> lock(mu_);
      grow(std::min(n - 1, kMaxWorkers));
      queue_.push_back(&job);
    }
    wake_.notify_all();
    task(0);
    std::unique_lock<std::mutex> lock(mu_);
    // Help with our own job while tasks are unclaimed: no waiting for a busy or absent worker.
    while (job.next < job.n) {
      const int i = job.next++;
      if (job.next == job.n) remove(&job);
      lock.unlock();
      task(i);
      lock.lock();
      ++job.done;
    }
    job.finished.wait(lock, [&] { return job.done == job.n; });
  }

 private:
  void grow(int want) {
    while (static_cast<int>(workers_) < want) {
      std::thread([this] { work(); }).detach();
      ++workers_;
    }
  }

  void remove(Job* job) { queue_.erase(std::find(queue_.begin(), queue_.end(), job)); }

  void work() {
    std::unique_lock<std::mutex> lock(mu_);
    for (;;) {
      wake_.wait(lock, [&] { return !queue_.empty(); });
      Job* job = queue_.front();
      const int i = job->next++;
      if (job->next == job->n) remove(job);
      lock.unlock();
      (*job->task)(i);
      lock.lock();
      if (++job->done == job->n) job->finished.notify_one();
    }
  }

  std::mutex mu_;
  std::condition_variable wake_;
  std::deque<Job*> queue_;
  unsigned workers_ = 0;
};

Pool& pool() {
  // A forked child inherits the pool's memory but none of its threads (and maybe a mutex
  // locked by one of them): it gets a new pool, and the old one is left untouched.
  static std::mutex mu;
  static Pool* current = nullptr;
  static pid_t owner = 0;
  std::lock_guard<std::mutex> lock(mu);
  const pid_t me = getpid();
  if (current == nullptr || owner != me) {
    current = new Pool();  // never freed: detached workers may still reference it at exit
    owner = me;
  }
  return *current;
}

}  // namespace

void parallel_for(int n, const std::function<void(int)>& task) {
  if (n <= 0) return;
  if (n == 1) return task(0);
  pool().run(n, task);
}

}  // namespace hsr
