// The project's label set in the database (canonical labels plus those label maps add).
#pragma once

#include <array>
#include <cstdint>
#include <map>
#include <optional>
#include <string>

#include "sql/connection.h"

namespace geolift::sql {

// name -> id of every label in the database.
std::map<std::string, int> LoadLabelIds(Connection& conn);

// The id of `name`, adding it (with `colour`, or a generated one) when it is new. Extra labels get
// ids from 16 up, leaving room for future canonical ones.
int EnsureLabel(Connection& conn, const std::string& name,
                std::optional<std::array<uint8_t, 3>> colour = std::nullopt);

}  // namespace geolift::sql
