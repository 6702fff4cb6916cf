// What the project holds, for `geolift info`.
#pragma once
#include <nlohmann/json.hpp>
#include "sql/connection.h"
namespace geolift::query {
nlohmann::json ProjectInfo(sql::Connection& conn);
}
