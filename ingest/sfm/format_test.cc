#include <gtest/gtest.h>
#include "ingest/sfm/reconstruction.h"
TEST(SfmFormat, Placeholder) {}
