#include "ingest/sfm/reconstruction.h"
