#include "query/info.h"
namespace geolift::query {
nlohmann::json ProjectInfo(sql::Connection& conn) { return {}; }
}
