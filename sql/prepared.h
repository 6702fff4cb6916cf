// Statements prepared once per connection: for queries a server runs on every request, the parse
// and plan are done on a connection's first use of the statement instead of every time.
#pragma once

#include <string>
#include <vector>

#include "sql/connection.h"

namespace geolift::sql {

// Runs `sql` ($1..$n parameters) as the prepared statement `name` of `conn`, preparing it when the
// connection does not have it yet (a new connection, or one the server restarted). One name, one
// text: the caller keeps them paired. Throws Error with the server's reason, like ExecParams.
Result ExecPrepared(Connection& conn, const char* name, const std::string& sql,
                    const std::vector<Param>& params);

}  // namespace geolift::sql
