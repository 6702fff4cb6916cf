#include "tests/synth/colmap_database.h"

#include <sqlite3.h>

#include <map>
#include <memory>
#include <system_error>

#include "core/error.h"

namespace geolift::synth {
namespace {

constexpr int64_t kMaxImageId = 2147483647;

// COLMAP 3.8's schema, as `colmap database_creator` writes it.
constexpr const char* kSchema = R"sql(
CREATE TABLE cameras (
  camera_id INTEGER PRIMARY KEY AUTOINCREMENT NOT NULL,
  model INTEGER NOT NULL,
  width INTEGER NOT NULL,
  height INTEGER NOT NULL,
  params BLOB,
  prior_focal_length INTEGER NOT NULL);
CREATE TABLE images (
  image_id INTEGER PRIMARY KEY AUTOINCREMENT NOT NULL,
  name TEXT NOT NULL UNIQUE,
  camera_id INTEGER NOT NULL,
  prior_qw REAL, prior_qx REAL, prior_qy REAL, prior_qz REAL,
  prior_tx REAL, prior_ty REAL, prior_tz REAL,
  CONSTRAINT image_id_check CHECK(image_id >= 0 and image_id < 2147483647),
  FOREIGN KEY(camera_id) REFERENCES cameras(camera_id));
CREATE UNIQUE INDEX index_name ON images(name);
CREATE TABLE keypoints (
  image_id INTEGER PRIMARY KEY NOT NULL,
  rows INTEGER NOT NULL,
  cols INTEGER NOT NULL,
  data BLOB,
  FOREIGN KEY(image_id) REFERENCES images(image_id) ON DELETE CASCADE);
CREATE TABLE descriptors (
  image_id INTEGER PRIMARY KEY NOT NULL,
  rows INTEGER NOT NULL,
  cols INTEGER NOT NULL,
  data BLOB,
  FOREIGN KEY(image_id) REFERENCES images(image_id) ON DELETE CASCADE);
CREATE TABLE matches (
  pair_id INTEGER PRIMARY KEY NOT NULL,
  rows INTEGER NOT NULL,
  cols INTEGER NOT NULL,
  data BLOB);
CREATE TABLE two_view_geometries (
  pair_id INTEGER PRIMARY KEY NOT NULL,
  rows INTEGER NOT NULL,
  cols INTEGER NOT NULL,
  data BLOB,
  config INTEGER NOT NULL,
  F BLOB, E BLOB, H BLOB, qvec BLOB, tvec BLOB);
)sql";

struct DbCloser {
  void operator()(sqlite3* db) const { sqlite3_close(db); }
};
struct StatementFinalizer {
  void operator()(sqlite3_stmt* statement) const { sqlite3_finalize(statement); }
};

// One open database file and the statements run on it.
class Db {
 public:
  explicit Db(const std::filesystem::path& path) : path_(path.string()) {
    sqlite3* raw = nullptr;
    const int rc =
        sqlite3_open_v2(path_.c_str(), &raw, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE, nullptr);
    db_.reset(raw);
    if (rc != SQLITE_OK) Fail("{}: cannot create the COLMAP database: {}", path_, Message());
  }

  void Exec(const char* sql) {
    if (sqlite3_exec(db_.get(), sql, nullptr, nullptr, nullptr) != SQLITE_OK)
      Fail("{}: {}", path_, Message());
  }

  // A prepared statement, bound by Bind* and run by Step.
  class Statement {
   public:
    Statement(Db& db, const char* sql) : db_(db) {
      sqlite3_stmt* raw = nullptr;
      if (sqlite3_prepare_v2(db.db_.get(), sql, -1, &raw, nullptr) != SQLITE_OK)
        Fail("{}: {}", db.path_, db.Message());
      statement_.reset(raw);
    }
    void Int(int index, int64_t value) {
      Check(sqlite3_bind_int64(statement_.get(), index, value));
    }
    void Text(int index, const std::string& value) {
      Check(sqlite3_bind_text(statement_.get(), index, value.data(), static_cast<int>(value.size()),
                              SQLITE_TRANSIENT));
    }
    void Blob(int index, const void* data, size_t bytes) {
      Check(sqlite3_bind_blob64(statement_.get(), index, data, bytes, SQLITE_TRANSIENT));
    }
    void Null(int index) { Check(sqlite3_bind_null(statement_.get(), index)); }
    void Step() {
      if (sqlite3_step(statement_.get()) != SQLITE_DONE) Fail("{}: {}", db_.path_, db_.Message());
      sqlite3_reset(statement_.get());
      sqlite3_clear_bindings(statement_.get());
    }

   private:
    void Check(int rc) {
      if (rc != SQLITE_OK) Fail("{}: {}", db_.path_, db_.Message());
    }
    Db& db_;
    std::unique_ptr<sqlite3_stmt, StatementFinalizer> statement_;
  };

 private:
  std::string Message() const { return db_ ? sqlite3_errmsg(db_.get()) : "out of memory"; }
  std::string path_;
  std::unique_ptr<sqlite3, DbCloser> db_;
};

// A 3x3 matrix as COLMAP stores one: row-major float64.
std::array<double, 9> RowMajor(const Eigen::Matrix3d& m) {
  std::array<double, 9> out{};
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) out[3 * r + c] = m(r, c);
  }
  return out;
}

void WriteCameras(Db& db, const std::vector<ColmapDbCamera>& cameras) {
  Db::Statement insert(db,
                       "INSERT INTO cameras (camera_id, model, width, height, params, "
                       "prior_focal_length) VALUES (?1, ?2, ?3, ?4, ?5, ?6)");
  for (const ColmapDbCamera& camera : cameras) {
    insert.Int(1, camera.camera_id);
    insert.Int(2, camera.model_id);
    insert.Int(3, camera.width);
    insert.Int(4, camera.height);
    insert.Blob(5, camera.params.data(), camera.params.size() * sizeof(double));
    insert.Int(6, camera.prior_focal_length ? 1 : 0);
    insert.Step();
  }
}

void WriteImages(Db& db, const std::vector<ColmapDbImage>& images) {
  Db::Statement image(db, "INSERT INTO images (image_id, name, camera_id) VALUES (?1, ?2, ?3)");
  Db::Statement keypoints(
      db, "INSERT INTO keypoints (image_id, rows, cols, data) VALUES (?1, ?2, 6, ?3)");
  Db::Statement descriptors(
      db, "INSERT INTO descriptors (image_id, rows, cols, data) VALUES (?1, ?2, 128, ?3)");
  for (const ColmapDbImage& im : images) {
    if (im.keypoints.size() % 6 != 0 || im.descriptors.size() != im.Rows() * 128)
      Fail(
          "COLMAP database: image {} has {} keypoint floats and {} descriptor bytes, not rows x 6 "
          "and the same rows x 128",
          im.name, im.keypoints.size(), im.descriptors.size());
    image.Int(1, im.image_id);
    image.Text(2, im.name);
    image.Int(3, im.camera_id);
    image.Step();
    keypoints.Int(1, im.image_id);
    keypoints.Int(2, static_cast<int64_t>(im.Rows()));
    keypoints.Blob(3, im.keypoints.data(), im.keypoints.size() * sizeof(float));
    keypoints.Step();
    descriptors.Int(1, im.image_id);
    descriptors.Int(2, static_cast<int64_t>(im.Rows()));
    descriptors.Blob(3, im.descriptors.data(), im.descriptors.size());
    descriptors.Step();
  }
}

void CheckPair(const ColmapDbPair& pair, const std::map<int64_t, size_t>& rows) {
  if (!(pair.image_id1 < pair.image_id2))
    Fail("COLMAP database: pair ({}, {}) is not in increasing order", pair.image_id1,
         pair.image_id2);
  const auto a = rows.find(pair.image_id1), b = rows.find(pair.image_id2);
  if (a == rows.end() || b == rows.end())
    Fail("COLMAP database: pair ({}, {}) names an unknown image", pair.image_id1, pair.image_id2);
  for (const auto& [i, j] : pair.matches) {
    if (i >= a->second || j >= b->second)
      Fail("COLMAP database: match ({}, {}) of pair ({}, {}) is out of range", i, j, pair.image_id1,
           pair.image_id2);
  }
}

void WritePairs(Db& db, const std::vector<ColmapDbPair>& pairs,
                const std::map<int64_t, size_t>& rows) {
  Db::Statement matches(db,
                        "INSERT INTO matches (pair_id, rows, cols, data) VALUES (?1, ?2, 2, ?3)");
  Db::Statement geometry(db,
                         "INSERT INTO two_view_geometries (pair_id, rows, cols, data, config, F, "
                         "E, H, qvec, tvec) VALUES (?1, ?2, 2, ?3, ?4, ?5, ?6, ?7, ?8, ?9)");
  for (const ColmapDbPair& pair : pairs) {
    CheckPair(pair, rows);
    const int64_t id = ColmapPairId(pair.image_id1, pair.image_id2);
    const auto n = static_cast<int64_t>(pair.matches.size());
    const size_t bytes = pair.matches.size() * 2 * sizeof(uint32_t);
    matches.Int(1, id);
    matches.Int(2, n);
    matches.Blob(3, pair.matches.data(), bytes);
    matches.Step();
    const auto f = RowMajor(pair.F), e = RowMajor(pair.E), h = RowMajor(pair.H);
    const Eigen::Quaterniond& q = pair.cam2_from_cam1_rotation;
    const std::array<double, 4> qvec = {q.w(), q.x(), q.y(), q.z()};
    const Eigen::Vector3d& t = pair.cam2_from_cam1_translation;
    const std::array<double, 3> tvec = {t.x(), t.y(), t.z()};
    geometry.Int(1, id);
    geometry.Int(2, n);
    geometry.Blob(3, pair.matches.data(), bytes);
    geometry.Int(4, pair.config);
    geometry.Blob(5, f.data(), sizeof(f));
    geometry.Blob(6, e.data(), sizeof(e));
    geometry.Blob(7, h.data(), sizeof(h));
    geometry.Blob(8, qvec.data(), sizeof(qvec));
    geometry.Blob(9, tvec.data(), sizeof(tvec));
    geometry.Step();
  }
}

}  // namespace

int64_t ColmapPairId(int64_t image_id1, int64_t image_id2) {
  if (image_id1 > image_id2) std::swap(image_id1, image_id2);
  return image_id1 * kMaxImageId + image_id2;
}

void WriteColmapDatabase(const std::filesystem::path& path,
                         const std::vector<ColmapDbCamera>& cameras,
                         const std::vector<ColmapDbImage>& images,
                         const std::vector<ColmapDbPair>& pairs) {
  std::error_code error;
  std::filesystem::remove(path, error);
  if (error) Fail("{}: cannot replace it: {}", path.string(), error.message());
  std::map<int64_t, size_t> rows;
  for (const ColmapDbImage& image : images) rows[image.image_id] = image.Rows();
  Db db(path);
  db.Exec(kSchema);
  db.Exec("BEGIN");
  WriteCameras(db, cameras);
  WriteImages(db, images);
  WritePairs(db, pairs, rows);
  db.Exec("COMMIT");
}

}  // namespace geolift::synth
