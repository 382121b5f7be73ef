#include "hsr/sync.hpp"

#include <cmath>
#include <sstream>
#include <stdexcept>
#include <string>
#include <utility>

namespace hsr {
namespace {

std::string num(double v) {
  std::ostringstream s;
  s.precision(17);
  s << v;
  return s.str();
}

}  // namespace

ApproximateTimeSync::ApproximateTimeSync(int n_sources, int queue_size, double max_interval,
                                         double age_penalty,
                                         std::vector<double> inter_message_lower_bound)
    : n_sources_(n_sources),
      queue_size_(queue_size),
      max_interval_(max_interval),
      age_penalty_(age_penalty),
      lower_bound_(std::move(inter_message_lower_bound)) {
  if (n_sources < 2)
    throw std::invalid_argument("n_sources must be >= 2, got " + std::to_string(n_sources));
  if (queue_size < 1)
    throw std::invalid_argument("queue_size must be >= 1, got " + std::to_string(queue_size));
  if (std::isnan(max_interval) || max_interval < 0)
    throw std::invalid_argument("max_interval must be >= 0 seconds (+inf for no limit), got " +
                                num(max_interval));
  if (!std::isfinite(age_penalty) || age_penalty < 0)
    throw std::invalid_argument("age_penalty must be finite and >= 0, got " + num(age_penalty));
  if (lower_bound_.empty()) lower_bound_.assign(static_cast<std::size_t>(n_sources), 0.0);
  if (lower_bound_.size() != static_cast<std::size_t>(n_sources))
    throw std::invalid_argument(
        "inter_message_lower_bound must have n_sources = " + std::to_string(n_sources) +
        " values, got " + std::to_string(lower_bound_.size()));
  for (std::size_t i = 0; i < lower_bound_.size(); ++i)
    if (!std::isfinite(lower_bound_[i]) || lower_bound_[i] < 0)
      throw std::invalid_argument("inter_message_lower_bound[" + std::to_string(i) +
                                  "] must be finite and >= 0 seconds, got " + num(lower_bound_[i]));
  reset();
}

void ApproximateTimeSync::reset() {
  const auto k = static_cast<std::size_t>(n_sources_);
  queues_.assign(k, Queue{});
  num_non_empty_ = 0;
  candidate_.clear();
  candidate_start_ = candidate_end_ = pivot_time_ = 0.0;
  pivot_ = kNoPivot;
  has_dropped_.assign(k, false);
  last_stamp_.assign(k, 0.0);
  has_last_stamp_.assign(k, false);
  dropped_count_.assign(k, 0);
  published_ = 0;
}

std::size_t ApproximateTimeSync::pending(int source) const {
  if (source < 0 || source >= n_sources_)
    throw std::invalid_argument("source must be in [0, " + std::to_string(n_sources_) + "), got " +
                                std::to_string(source));
  const Queue& q = queues_[static_cast<std::size_t>(source)];
  return q.deque.size() + q.past.size();
}

void ApproximateTimeSync::drop(int i, const SyncMessage& m) {
  ++dropped_count_[static_cast<std::size_t>(i)];
  if (dropped_out_) dropped_out_->push_back(SyncDropped{i, m});
}

// ROS dequeDeleteFront: discards the front of deque i (non-empty).
void ApproximateTimeSync::delete_front(int i) {
  auto& d = queues_[static_cast<std::size_t>(i)].deque;
  drop(i, d.front());
  d.pop_front();
  if (d.empty()) --num_non_empty_;
}

// ROS dequeMoveFrontToPast: the front of deque i (non-empty) goes to the back of past i.
void ApproximateTimeSync::move_front_to_past(int i) {
  Queue& q = queues_[static_cast<std::size_t>(i)];
  q.past.push_back(q.deque.front());
  q.deque.pop_front();
  if (q.deque.empty()) --num_non_empty_;
}

// ROS recover(n): the last n messages of past i go back, in order, to the front of deque i.
// The caller has zeroed num_non_empty_ and recovers every source, so it is recounted here.
void ApproximateTimeSync::recover(int i, std::size_t n) {
  Queue& q = queues_[static_cast<std::size_t>(i)];
  for (; n > 0 && !q.past.empty(); --n) {
    q.deque.push_front(q.past.back());
    q.past.pop_back();
  }
  if (!q.deque.empty()) ++num_non_empty_;
}

void ApproximateTimeSync::recover_all(int i) {
  recover(i, queues_[static_cast<std::size_t>(i)].past.size());
}

// ROS makeCandidate: the fronts of all deques (all non-empty) become the candidate; the past
// messages can no longer be part of any set and are discarded.
void ApproximateTimeSync::make_candidate() {
  candidate_.clear();
  for (const Queue& q : queues_) candidate_.push_back(q.deque.front());
  for (int i = 0; i < n_sources_; ++i) {
    auto& past = queues_[static_cast<std::size_t>(i)].past;
    for (const SyncMessage& m : past) drop(i, m);
    past.clear();
  }
}

// ROS publishCandidate: emits the candidate, then brings every past message back and removes
// each source's oldest message, which is the candidate's (every message older than it was
// discarded by make_candidate; every one moved to past since is younger).
void ApproximateTimeSync::publish_candidate() {
  if (sets_out_) sets_out_->push_back(candidate_);
  ++published_;
  candidate_.clear();
  pivot_ = kNoPivot;
  num_non_empty_ = 0;
  for (int i = 0; i < n_sources_; ++i) {
    Queue& q = queues_[static_cast<std::size_t>(i)];
    while (!q.past.empty()) {
      q.deque.push_front(q.past.back());
      q.past.pop_back();
    }
    if (!q.deque.empty()) q.deque.pop_front();  // never empty: it holds the candidate's message
    if (!q.deque.empty()) ++num_non_empty_;
  }
}

// ROS getCandidateBoundary (all deques non-empty). end: the latest front, ties to the last
// source; start: the earliest front, ties to the first source.
void ApproximateTimeSync::boundary(bool end, int& index, double& time) const {
  index = 0;
  time = queues_[0].deque.front().stamp;
  for (int i = 1; i < n_sources_; ++i) {
    const double t = queues_[static_cast<std::size_t>(i)].deque.front().stamp;
    if ((t < time) != end) {
      time = t;
      index = i;
    }
  }
}

// ROS getVirtualTime (a pivot exists): the front's stamp, or for an empty deque the earliest
// stamp its next message could have: max(pivot time, last stamp + inter-message lower bound).
double ApproximateTimeSync::virtual_time(int i) const {
  const Queue& q = queues_[static_cast<std::size_t>(i)];
  if (!q.deque.empty()) return q.deque.front().stamp;
  // past is non-empty here: the candidate's message of source i is in it. Guarded anyway.
  if (q.past.empty()) return pivot_time_;
  const double bound = q.past.back().stamp + lower_bound_[static_cast<std::size_t>(i)];
  return bound > pivot_time_ ? bound : pivot_time_;
}

void ApproximateTimeSync::virtual_boundary(bool end, int& index, double& time) const {
  index = 0;
  time = virtual_time(0);
  for (int i = 1; i < n_sources_; ++i) {
    const double t = virtual_time(i);
    if ((t < time) != end) {
      time = t;
      index = i;
    }
  }
}

// ROS process(), step for step.
void ApproximateTimeSync::process() {
  const double scale = 1.0 + age_penalty_;
  while (num_non_empty_ == n_sources_) {
    int end_index, start_index;
    double end_time, start_time;
    boundary(true, end_index, end_time);
    boundary(false, start_index, start_time);
    for (int i = 0; i < n_sources_; ++i)
      if (i != end_index) has_dropped_[static_cast<std::size_t>(i)] = false;
    if (pivot_ == kNoPivot) {
      if (end_time - start_time > max_interval_) {
        delete_front(start_index);  // too wide to be a set: its oldest message is too old
        continue;
      }
      if (has_dropped_[static_cast<std::size_t>(end_index)]) {
        delete_front(start_index);  // the would-be pivot lost messages: not a safe pivot
        continue;
      }
      make_candidate();
      candidate_start_ = start_time;
      candidate_end_ = end_time;
      pivot_ = end_index;
      pivot_time_ = end_time;
      move_front_to_past(start_index);
    } else {
      if ((end_time - candidate_end_) * scale >= (start_time - candidate_start_)) {
        move_front_to_past(start_index);  // not better than the candidate
      } else {
        make_candidate();  // better: same pivot and pivot time
        candidate_start_ = start_time;
        candidate_end_ = end_time;
        move_front_to_past(start_index);
      }
    }
    if (start_index == pivot_) {
      publish_candidate();  // every candidate for this pivot has been examined
    } else if ((end_time - candidate_end_) * scale >= (pivot_time_ - candidate_start_)) {
      publish_candidate();  // any later candidate spans [pivot_time, end_time]: already worse
    } else if (num_non_empty_ < n_sources_) {
      // Try to prove optimality with optimistic (virtual) times for the messages not yet here.
      std::vector<std::size_t> virtual_moves(static_cast<std::size_t>(n_sources_), 0);
      while (true) {
        int v_end_index, v_start_index;
        double v_end_time, v_start_time;
        virtual_boundary(true, v_end_index, v_end_time);
        virtual_boundary(false, v_start_index, v_start_time);
        if ((v_end_time - candidate_end_) * scale >= (pivot_time_ - candidate_start_)) {
          publish_candidate();  // proven optimal; this also undoes the virtual moves
          break;
        }
        // ROS asserts start != pivot and start_time < pivot_time here (the two tests are
        // complementary when start_time == pivot_time); an empty start deque is checked too so
        // that no input can make this read an empty deque.
        if ((v_end_time - candidate_end_) * scale < (v_start_time - candidate_start_) ||
            queues_[static_cast<std::size_t>(v_start_index)].deque.empty()) {
          // A virtual candidate could beat ours: no proof. Undo the virtual moves.
          num_non_empty_ = 0;
          for (int i = 0; i < n_sources_; ++i)
            recover(i, virtual_moves[static_cast<std::size_t>(i)]);
          break;
        }
        move_front_to_past(v_start_index);
        ++virtual_moves[static_cast<std::size_t>(v_start_index)];
      }
    }
  }
}

std::vector<SyncSet> ApproximateTimeSync::push(int source, double stamp, std::uint64_t id,
                                               std::vector<SyncDropped>* dropped) {
  if (source < 0 || source >= n_sources_)
    throw std::invalid_argument("source must be in [0, " + std::to_string(n_sources_) + "), got " +
                                std::to_string(source));
  if (!std::isfinite(stamp)) throw std::invalid_argument("stamp must be finite, got " + num(stamp));

  std::vector<SyncSet> sets;
  struct Outputs {  // points the helpers at this call's outputs, and away from them after
    ApproximateTimeSync* self;
    ~Outputs() { self->sets_out_ = nullptr, self->dropped_out_ = nullptr; }
  } outputs{this};
  sets_out_ = &sets;
  dropped_out_ = dropped;
  const auto i = static_cast<std::size_t>(source);
  const SyncMessage msg{stamp, id};

  if (has_last_stamp_[i] && stamp < last_stamp_[i]) {
    // Out of order: ROS warns and keeps it, which breaks the sorted deques its search relies
    // on. Here it is discarded.
    drop(source, msg);
  } else {
    last_stamp_[i] = stamp;
    has_last_stamp_[i] = true;
    Queue& q = queues_[i];
    q.deque.push_back(msg);
    if (q.deque.size() == 1) {
      ++num_non_empty_;
      if (num_non_empty_ == n_sources_) process();
    }
    // During process() the queue may briefly hold queue_size + 1 messages, as in ROS.
    if (q.deque.size() + q.past.size() > static_cast<std::size_t>(queue_size_)) {
      // Cancel the search in progress, then drop the oldest message of this source.
      num_non_empty_ = 0;
      for (int j = 0; j < n_sources_; ++j) recover_all(j);
      // deque.size() >= 2 here, so it stays non-empty and num_non_empty_ is still right.
      drop(source, q.deque.front());
      q.deque.pop_front();
      has_dropped_[i] = true;
      if (pivot_ != kNoPivot) {
        candidate_.clear();
        pivot_ = kNoPivot;
        process();
      }
    }
  }
  return sets;
}

}  // namespace hsr
