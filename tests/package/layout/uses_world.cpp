// A user's file holding the package's fixed-size Eigen types (tests/package/layout/CMakeLists.txt).
#include "blocks/learn/data.h"

blocks::learn::World CopyOf(const blocks::learn::World& world) { return world; }
