// The advisory lock that serialises the check-then-create steps of concurrent geolift commands
// (the project and its CRS, a layer, a reconstruction): the second command waits for the first to
// commit and then sees what it made, instead of failing on a unique key.
#pragma once

#include "sql/connection.h"

namespace geolift::sql {

// Takes the project's creation lock until the end of the current transaction, waiting (and saying
// so) while another command holds it. One lock for every such step, so that commands taking it in
// any order cannot deadlock.
void LockProjectCreation(Connection& conn);

}  // namespace geolift::sql
