#include "sql/labels.h"

#include "core/error.h"
#include "core/labels.h"

namespace geolift::sql {

std::map<std::string, int> LoadLabelIds(Connection& conn) {
  std::map<std::string, int> out;
  Result r = conn.Exec("SELECT name, id FROM labels");
  for (int i = 0; i < r.Rows(); ++i)
    out.emplace(std::string(r.Text(i, 0)), static_cast<int>(r.Int(i, 1)));
  return out;
}

namespace {

// The id of label `name` if it exists (its colour set to `colour` unless it is canonical).
std::optional<int> ExistingLabel(Connection& conn, const std::string& name,
                                 std::optional<std::array<uint8_t, 3>> colour) {
  Result existing = conn.Query("SELECT id FROM labels WHERE name = $1", name);
  if (existing.Rows() != 1) return std::nullopt;
  const int id = static_cast<int>(existing.Int(0, 0));
  if (colour) {
    conn.Query(
        "UPDATE labels SET color_r = $2, color_g = $3, color_b = $4 WHERE id = $1 AND NOT "
        "canonical",
        id, (*colour)[0], (*colour)[1], (*colour)[2]);
  }
  return id;
}

}  // namespace

int EnsureLabel(Connection& conn, const std::string& name,
                std::optional<std::array<uint8_t, 3>> colour) {
  if (!IsValidLabelName(name)) Fail("'{}' is not a valid label name", name);
  if (auto id = ExistingLabel(conn, name, colour)) return *id;
  conn.Exec("LOCK TABLE labels IN SHARE ROW EXCLUSIVE MODE");
  // Another command may have added it while this one waited for the lock.
  if (auto id = ExistingLabel(conn, name, colour)) return *id;
  Result next = conn.Exec("SELECT greatest(16, coalesce(max(id) + 1, 16)) FROM labels");
  const int id = static_cast<int>(next.Int(0, 0));
  if (id > 255) Fail("too many labels (label ids are 0-255, to fit 8-bit label images)");
  const std::array<uint8_t, 3> rgb = colour.value_or(ColourForExtraLabel(id));
  conn.Query("INSERT INTO labels (id, name, color_r, color_g, color_b) VALUES ($1, $2, $3, $4, $5)",
             id, name, rgb[0], rgb[1], rgb[2]);
  return id;
}

}  // namespace geolift::sql
