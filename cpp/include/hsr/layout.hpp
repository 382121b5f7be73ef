#pragma once
namespace hsr {}
