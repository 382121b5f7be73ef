#pragma once
// ApproximateTimeSync: ROS message_filters' ApproximateTime policy (placeholder, being written).
namespace hsr {}
