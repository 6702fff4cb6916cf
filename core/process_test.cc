#include <gtest/gtest.h>
#include "core/labels.h"
TEST(Process, Placeholder) {}
