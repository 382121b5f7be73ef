#pragma once
// ApproximateTimeSync: the ApproximateTime policy of ROS1 message_filters
// (sync_policies/approximate_time.h), re-implemented without ROS for any number of sources.
// See docs/sync.md for the algorithm, its guarantees and every deviation from ROS.
#include <cstdint>
#include <deque>
#include <limits>
#include <vector>

namespace hsr {

// One message as the synchronizer sees it: its stamp in seconds and an opaque id chosen by the
// caller (the synchronizer never interprets it; ids need not be unique).
struct SyncMessage {
  double stamp = 0.0;
  std::uint64_t id = 0;
};

// A published set: element i is the message of source i.
using SyncSet = std::vector<SyncMessage>;

// A message discarded without ever being part of a published set.
struct SyncDropped {
  int source = 0;
  SyncMessage message;
};

// Pairs messages of n_sources streams by stamp, like message_filters::Synchronizer with the
// ApproximateTime policy: every message is used in at most one set, sets come out in time
// order and do not overlap, and each published set is the one of smallest time span among the
// sets that could still be formed (up to age_penalty, see docs/sync.md).
//
// Not thread-safe: one caller at a time.
class ApproximateTimeSync {
 public:
  // n_sources >= 2; queue_size >= 1 messages held per source; max_interval >= 0 seconds (not
  // NaN; +inf = no limit), the widest span a set may have; age_penalty finite and >= 0;
  // inter_message_lower_bound: empty (all 0) or n_sources finite values >= 0, the smallest
  // gap between two stamps of a source, used to publish early (ROS setInterMessageLowerBound).
  // Throws std::invalid_argument naming the offending argument.
  explicit ApproximateTimeSync(int n_sources, int queue_size = 10,
                               double max_interval = std::numeric_limits<double>::infinity(),
                               double age_penalty = 0.1,
                               std::vector<double> inter_message_lower_bound = {});

  // Adds a message of `source` (0 <= source < n_sources) with a finite `stamp`, and returns the
  // sets it completed, oldest first. Where `dropped` is given, every message discarded during
  // this call (this one included, when it arrives out of order) is appended to it. A stamp
  // older than the last one accepted on the same source is discarded and counted as dropped
  // (ROS only warns). Throws std::invalid_argument (bad source or stamp) before changing state.
  std::vector<SyncSet> push(int source, double stamp, std::uint64_t id,
                            std::vector<SyncDropped>* dropped = nullptr);

  // Forgets every held message and zeroes the counters: the state right after construction.
  void reset();

  int n_sources() const { return n_sources_; }
  int queue_size() const { return queue_size_; }
  double max_interval() const { return max_interval_; }
  double age_penalty() const { return age_penalty_; }
  const std::vector<double>& inter_message_lower_bound() const { return lower_bound_; }

  // Per source: messages discarded without being published (queue overflow, superseded by a
  // better candidate, too old to be in any set, out of order).
  const std::vector<std::uint64_t>& dropped() const { return dropped_count_; }
  // Sets published so far.
  std::uint64_t published() const { return published_; }
  // Messages of `source` held now, neither published nor dropped yet. For every source,
  // accepted-or-not pushes == published() + dropped()[source] + pending(source).
  std::size_t pending(int source) const;

 private:
  struct Queue {
    std::deque<SyncMessage> deque;  // messages not yet examined, oldest first
    std::vector<SyncMessage> past;  // examined for the current pivot, kept for recovery
  };
  static constexpr int kNoPivot = -1;

  void drop(int i, const SyncMessage& m);
  void delete_front(int i);
  void move_front_to_past(int i);
  void recover(int i, std::size_t n);
  void recover_all(int i);
  void make_candidate();
  void publish_candidate();
  void boundary(bool end, int& index, double& time) const;
  double virtual_time(int i) const;
  void virtual_boundary(bool end, int& index, double& time) const;
  void process();

  int n_sources_;
  int queue_size_;
  double max_interval_;
  double age_penalty_;
  std::vector<double> lower_bound_;

  std::vector<Queue> queues_;
  int num_non_empty_ = 0;
  SyncSet candidate_;
  double candidate_start_ = 0.0, candidate_end_ = 0.0, pivot_time_ = 0.0;
  int pivot_ = kNoPivot;
  std::vector<bool> has_dropped_;
  std::vector<double> last_stamp_;
  std::vector<bool> has_last_stamp_;

  std::vector<std::uint64_t> dropped_count_;
  std::uint64_t published_ = 0;

  // Outputs of the push in progress.
  std::vector<SyncSet>* sets_out_ = nullptr;
  std::vector<SyncDropped>* dropped_out_ = nullptr;
};

}  // namespace hsr
