#include "vgl/server/store.hpp"

#include <sqlite3.h>

#include <chrono>
#include <cstdio>
#include <cstring>
#include <stdexcept>
#include <tuple>
#include <vector>

namespace vgl::server {

namespace {

// Schema versions: kMigrations[v] takes the store from user_version v to v + 1.
// Records are stored as a blob of doubles in kRecordColumns order (exact values, so a curve
// read back is bitwise what the engine produced); a change of the columns needs a migration.
constexpr const char* kMigrations[] = {
    R"sql(
CREATE TABLE tests (
  id INTEGER PRIMARY KEY AUTOINCREMENT,
  name TEXT NOT NULL,
  status TEXT NOT NULL,
  priority INTEGER NOT NULL DEFAULT 0,
  series_id INTEGER,
  request TEXT NOT NULL,
  progress REAL NOT NULL DEFAULT 0,
  phase TEXT NOT NULL DEFAULT '',
  eta_s REAL NOT NULL DEFAULT 0,
  summary TEXT, cost TEXT, notes TEXT, error TEXT,
  estimated_s REAL NOT NULL DEFAULT 0,
  particle_steps INTEGER NOT NULL DEFAULT 0,
  created_at REAL NOT NULL, started_at REAL, finished_at REAL);
CREATE INDEX tests_status ON tests(status, priority, id);
CREATE INDEX tests_series ON tests(series_id);
CREATE TABLE records (
  test_id INTEGER NOT NULL REFERENCES tests(id) ON DELETE CASCADE,
  seq INTEGER NOT NULL,
  data BLOB NOT NULL,
  PRIMARY KEY (test_id, seq)) WITHOUT ROWID;
CREATE TABLE snapshots (
  test_id INTEGER NOT NULL REFERENCES tests(id) ON DELETE CASCADE,
  idx INTEGER NOT NULL,
  axial_strain REAL NOT NULL,
  fields TEXT NOT NULL,
  vtk BLOB NOT NULL,
  PRIMARY KEY (test_id, idx));
CREATE TABLE events (
  id INTEGER PRIMARY KEY AUTOINCREMENT,
  test_id INTEGER NOT NULL REFERENCES tests(id) ON DELETE CASCADE,
  at REAL NOT NULL,
  kind TEXT NOT NULL,
  data TEXT NOT NULL);
CREATE INDEX events_test ON events(test_id);
)sql",
    // A sweep: the tests of one submission (their series_id is the sweep's id) and its axes.
    R"sql(
CREATE TABLE sweeps (
  id INTEGER PRIMARY KEY,
  axes TEXT NOT NULL,
  labels TEXT NOT NULL,
  created_at REAL NOT NULL);
)sql",
    // 2 -> 3: snapshots hold the binary state (lab/snapshot.hpp) instead of VTK text; rows of
    // older stores keep their VTK text (served as .vtk) and have no state. Drawn PNGs are cached.
    R"sql(
ALTER TABLE snapshots ADD COLUMN stage TEXT NOT NULL DEFAULT 'shearing';
ALTER TABLE snapshots ADD COLUMN state BLOB;
CREATE TABLE snapshot_images (
  test_id INTEGER NOT NULL,
  idx INTEGER NOT NULL,
  options TEXT NOT NULL,
  png BLOB NOT NULL,
  used_at REAL NOT NULL,
  PRIMARY KEY (test_id, idx, options),
  FOREIGN KEY (test_id, idx) REFERENCES snapshots(test_id, idx) ON DELETE CASCADE) WITHOUT ROWID;
CREATE INDEX snapshot_images_used ON snapshot_images(used_at);
)sql",
};
constexpr int kSchemaVersion = static_cast<int>(std::size(kMigrations));

double now_s() { return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count(); }

[[noreturn]] void fail(sqlite3* db, const char* what) {
  throw StoreError(std::string("store: ") + what + ": " + sqlite3_errmsg(db), sqlite3_extended_errcode(db));
}

constexpr std::size_t kReserveBytes = 256 << 10;

// A prepared statement with positional binding; finalized on scope exit.
class Stmt {
 public:
  Stmt(sqlite3* db, const char* sql) : db_(db) {
    if (sqlite3_prepare_v2(db, sql, -1, &stmt_, nullptr) != SQLITE_OK) fail(db, "prepare");
  }
  ~Stmt() { sqlite3_finalize(stmt_); }
  Stmt(const Stmt&) = delete;
  Stmt& operator=(const Stmt&) = delete;

  Stmt& bind(int i, std::int64_t v) { return check(sqlite3_bind_int64(stmt_, i, v)); }
  Stmt& bind(int i, int v) { return check(sqlite3_bind_int64(stmt_, i, v)); }
  Stmt& bind(int i, double v) { return check(sqlite3_bind_double(stmt_, i, v)); }
  Stmt& bind(int i, std::string_view v) {
    return check(sqlite3_bind_text(stmt_, i, v.data(), static_cast<int>(v.size()), SQLITE_TRANSIENT));
  }
  Stmt& bind(int i, const char* v) { return bind(i, std::string_view(v)); }
  Stmt& bind(int i, const std::string& v) { return bind(i, std::string_view(v)); }
  Stmt& bind_blob(int i, const void* data, std::size_t size) {
    return check(sqlite3_bind_blob(stmt_, i, data, static_cast<int>(size), SQLITE_TRANSIENT));
  }
  Stmt& bind_null(int i) { return check(sqlite3_bind_null(stmt_, i)); }

  // true while a row is available
  bool step() {
    const int rc = sqlite3_step(stmt_);
    if (rc == SQLITE_ROW) return true;
    if (rc == SQLITE_DONE) return false;
    fail(db_, "step");
  }
  void run() {
    while (step()) {
    }
  }
  void reset() {
    sqlite3_reset(stmt_);
    sqlite3_clear_bindings(stmt_);
  }

  std::int64_t int64(int c) const { return sqlite3_column_int64(stmt_, c); }
  double real(int c) const { return sqlite3_column_double(stmt_, c); }
  bool is_null(int c) const { return sqlite3_column_type(stmt_, c) == SQLITE_NULL; }
  std::string text(int c) const {
    const auto* p = reinterpret_cast<const char*>(sqlite3_column_text(stmt_, c));
    return p ? std::string(p, static_cast<std::size_t>(sqlite3_column_bytes(stmt_, c))) : std::string();
  }
  std::string blob(int c) const {
    const auto* p = static_cast<const char*>(sqlite3_column_blob(stmt_, c));
    return p ? std::string(p, static_cast<std::size_t>(sqlite3_column_bytes(stmt_, c))) : std::string();
  }
  nlohmann::json json(int c) const {
    if (is_null(c)) return nullptr;
    return nlohmann::json::parse(text(c), nullptr, false);
  }

 private:
  Stmt& check(int rc) {
    if (rc != SQLITE_OK) fail(db_, "bind");
    return *this;
  }
  sqlite3* db_;
  sqlite3_stmt* stmt_ = nullptr;
};

class Transaction {
 public:
  explicit Transaction(sqlite3* db) : db_(db) { Stmt(db, "BEGIN IMMEDIATE").run(); }
  ~Transaction() {
    if (!committed_) sqlite3_exec(db_, "ROLLBACK", nullptr, nullptr, nullptr);
  }
  void commit() {
    Stmt(db_, "COMMIT").run();
    committed_ = true;
  }

 private:
  sqlite3* db_;
  bool committed_ = false;
};

constexpr const char* kTestColumns =
    "id, name, status, priority, series_id, request, progress, phase, eta_s, summary, cost, notes, error, "
    "estimated_s, particle_steps, created_at, started_at, finished_at";

TestRow read_test(const Stmt& s) {
  TestRow r;
  r.id = s.int64(0);
  r.name = s.text(1);
  r.status = parse_status(s.text(2)).value_or(TestStatus::failed);
  r.priority = static_cast<int>(s.int64(3));
  if (!s.is_null(4)) r.series_id = s.int64(4);
  r.request = s.json(5);
  r.progress = s.real(6);
  r.phase = s.text(7);
  r.eta_s = s.real(8);
  r.summary = s.json(9);
  r.cost = s.json(10);
  r.notes = s.json(11);
  r.error = s.text(12);
  r.estimated_s = s.real(13);
  r.particle_steps = s.int64(14);
  r.created_at = s.real(15);
  r.started_at = s.real(16);
  r.finished_at = s.real(17);
  return r;
}

}  // namespace

bool StoreError::fault() const {
  switch (code_ & 0xff) {
    case SQLITE_FULL:
    case SQLITE_IOERR:
    case SQLITE_READONLY:
    case SQLITE_CANTOPEN:
    case SQLITE_NOLFS:
    case SQLITE_CORRUPT:
    case SQLITE_NOTADB:
      return true;
    default:
      return false;
  }
}

std::string StoreError::reason() const {
  switch (code_ & 0xff) {
    case SQLITE_FULL:
      return "the disk holding the lab's database is full";
    case SQLITE_READONLY:
      return "the lab's database is read-only";
    case SQLITE_IOERR:
      return "the disk holding the lab's database reports an I/O error";
    case SQLITE_CANTOPEN:
      return "the lab's database file cannot be opened";
    case SQLITE_CORRUPT:
    case SQLITE_NOTADB:
      return "the lab's database file is damaged";
    default:
      return "the lab's database refused a write";
  }
}

std::string_view name_of(TestStatus status) {
  switch (status) {
    case TestStatus::queued:
      return "queued";
    case TestStatus::running:
      return "running";
    case TestStatus::done:
      return "done";
    case TestStatus::failed:
      return "failed";
    case TestStatus::cancelled:
      return "cancelled";
  }
  return "unknown";
}

std::optional<TestStatus> parse_status(std::string_view name) {
  for (auto s : {TestStatus::queued, TestStatus::running, TestStatus::done, TestStatus::failed, TestStatus::cancelled})
    if (name_of(s) == name) return s;
  return std::nullopt;
}

Store::Store(const std::string& path) {
  const int flags = SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_NOMUTEX;
  if (sqlite3_open_v2(path.c_str(), &db_, flags, nullptr) != SQLITE_OK) {
    const std::string msg = db_ ? sqlite3_errmsg(db_) : "out of memory";
    sqlite3_close(db_);
    throw std::runtime_error("store: cannot open " + path + ": " + msg);
  }
  sqlite3_busy_timeout(db_, 5000);
  exec("PRAGMA journal_mode=WAL");  // ":memory:" stays "memory", which is fine
  exec("PRAGMA synchronous=NORMAL");
  exec("PRAGMA foreign_keys=ON");
  migrate();
  if (path != ":memory:" && !path.empty()) {
    reserve_path_ = path + ".reserve";
    restore_reserve();
  }
}

template <class F>
auto Store::writing(F&& write) -> decltype(write()) {
  try {
    return write();
  } catch (const StoreError& e) {
    if (e.fault()) note_fault(e);
    throw;
  }
}

void Store::note_fault(const StoreError& e) {
  {
    std::lock_guard lock(fault_mutex_);
    fault_ = e.reason();
  }
  // Room for the writes that record the failure (the reserve is as large as many of them).
  if (!reserve_path_.empty()) std::remove(reserve_path_.c_str());
}

bool Store::restore_reserve() {
  if (reserve_path_.empty()) return true;
  std::FILE* f = std::fopen(reserve_path_.c_str(), "wb");
  if (!f) return false;
  static const std::vector<char> zeros(kReserveBytes, 0);
  const bool ok = std::fwrite(zeros.data(), 1, zeros.size(), f) == zeros.size() && std::fflush(f) == 0;
  if (std::fclose(f) != 0 || !ok) {
    std::remove(reserve_path_.c_str());
    return false;
  }
  return true;
}

std::string Store::fault() {
  std::lock_guard lock(fault_mutex_);
  return fault_;
}

bool Store::probe() {
  {
    std::lock_guard lock(fault_mutex_);
    if (fault_.empty()) return true;
    const auto now = std::chrono::steady_clock::now();
    if (now - last_probe_ < std::chrono::seconds(1)) return false;
    last_probe_ = now;
  }
  if (!restore_reserve()) return false;
  try {
    std::lock_guard lock(mutex_);
    // A write transaction that changes nothing but must take the write lock and the journal.
    Transaction tx(db_);
    Stmt(db_, "UPDATE tests SET id = id WHERE id = (SELECT MAX(id) FROM tests)").run();
    tx.commit();
  } catch (const StoreError&) {
    return false;
  }
  std::lock_guard lock(fault_mutex_);
  fault_.clear();
  return true;
}

Store::~Store() { sqlite3_close(db_); }

int Store::schema_version() { return kSchemaVersion; }

void Store::exec(const char* sql) {
  char* err = nullptr;
  if (sqlite3_exec(db_, sql, nullptr, nullptr, &err) != SQLITE_OK) {
    const std::string msg = err ? err : "?";
    sqlite3_free(err);
    throw std::runtime_error(std::string("store: ") + msg);
  }
}

void Store::migrate() {
  Stmt version(db_, "PRAGMA user_version");
  version.step();
  const int current = static_cast<int>(version.int64(0));
  if (current > kSchemaVersion)
    throw std::runtime_error("store: database schema version " + std::to_string(current) +
                             " is newer than this program's (" + std::to_string(kSchemaVersion) + ")");
  for (int v = current; v < kSchemaVersion; ++v) {
    Transaction tx(db_);
    exec(kMigrations[v]);
    // PRAGMA takes no bound parameters; the value is a compile-time integer, not user input.
    exec(("PRAGMA user_version=" + std::to_string(v + 1)).c_str());
    tx.commit();
  }
}

std::vector<std::int64_t> Store::insert_tests(const std::vector<NewTest>& tests, bool series) {
  return writing([&] {
    std::lock_guard lock(mutex_);
    Transaction tx(db_);
    Stmt insert(db_,
                "INSERT INTO tests (name, status, priority, series_id, request, estimated_s, particle_steps, created_at) "
                "VALUES (?1, 'queued', ?2, ?3, ?4, ?5, ?6, ?7)");
    std::vector<std::int64_t> ids;
    const double now = now_s();
    for (const auto& t : tests) {
      insert.reset();
      insert.bind(1, t.name).bind(2, t.priority);
      if (series && !ids.empty())
        insert.bind(3, ids.front());
      else
        insert.bind_null(3);
      insert.bind(4, t.request.dump()).bind(5, t.estimated_s).bind(6, t.particle_steps).bind(7, now);
      insert.run();
      ids.push_back(sqlite3_last_insert_rowid(db_));
    }
    if (series && !ids.empty()) Stmt(db_, "UPDATE tests SET series_id = ?1 WHERE id = ?1").bind(1, ids.front()).run();
    tx.commit();
    return ids;
  });
}

std::optional<TestRow> Store::test(std::int64_t id) {
  std::lock_guard lock(mutex_);
  Stmt s(db_, (std::string("SELECT ") + kTestColumns + " FROM tests WHERE id = ?1").c_str());
  s.bind(1, id);
  if (!s.step()) return std::nullopt;
  return read_test(s);
}

std::vector<TestRow> Store::list_tests(const TestFilter& f, std::int64_t& total) {
  std::lock_guard lock(mutex_);
  // NULL parameters switch a filter off, so one statement serves every combination.
  const char* where = " FROM tests WHERE (?1 IS NULL OR status = ?1) AND (?2 IS NULL OR series_id = ?2)";
  Stmt count(db_, (std::string("SELECT COUNT(*)") + where).c_str());
  Stmt rows(db_, (std::string("SELECT ") + kTestColumns + where + " ORDER BY id LIMIT ?3 OFFSET ?4").c_str());
  for (Stmt* s : {&count, &rows}) {
    if (f.status)
      s->bind(1, name_of(*f.status));
    else
      s->bind_null(1);
    if (f.series_id)
      s->bind(2, *f.series_id);
    else
      s->bind_null(2);
  }
  count.step();
  total = count.int64(0);
  rows.bind(3, f.limit).bind(4, f.offset);
  std::vector<TestRow> out;
  while (rows.step()) out.push_back(read_test(rows));
  return out;
}

std::optional<TestStatus> Store::status(std::int64_t id) {
  std::lock_guard lock(mutex_);
  Stmt s(db_, "SELECT status FROM tests WHERE id = ?1");
  s.bind(1, id);
  if (!s.step()) return std::nullopt;
  return parse_status(s.text(0));
}

void Store::mark_running(std::int64_t id) {
  return writing([&] {
    std::lock_guard lock(mutex_);
    Stmt(db_, "UPDATE tests SET status = 'running', started_at = ?2, progress = 0, phase = '', eta_s = 0 WHERE id = ?1")
        .bind(1, id)
        .bind(2, now_s())
        .run();
  });
}

void Store::mark_done(std::int64_t id, const lab::TestResult& result) {
  return writing([&] {
    std::lock_guard lock(mutex_);
    Stmt(db_,
         "UPDATE tests SET status = 'done', progress = 1, eta_s = 0, summary = ?2, cost = ?3, notes = ?4, "
         "finished_at = ?5 WHERE id = ?1")
        .bind(1, id)
        .bind(2, result.summary.dump())
        .bind(3, result.cost.dump())
        .bind(4, result.notes.dump())
        .bind(5, now_s())
        .run();
  });
}

void Store::mark_failed(std::int64_t id, const std::string& error) {
  return writing([&] {
    std::lock_guard lock(mutex_);
    Stmt(db_, "UPDATE tests SET status = 'failed', error = ?2, finished_at = ?3 WHERE id = ?1")
        .bind(1, id)
        .bind(2, error)
        .bind(3, now_s())
        .run();
  });
}

void Store::mark_cancelled(std::int64_t id) {
  return writing([&] {
    std::lock_guard lock(mutex_);
    Stmt(db_, "UPDATE tests SET status = 'cancelled', finished_at = ?2 WHERE id = ?1").bind(1, id).bind(2, now_s()).run();
  });
}

void Store::requeue(std::int64_t id) {
  return writing([&] {
    std::lock_guard lock(mutex_);
    Transaction tx(db_);
    Stmt(db_, "DELETE FROM records WHERE test_id = ?1").bind(1, id).run();
    Stmt(db_, "DELETE FROM snapshot_images WHERE test_id = ?1").bind(1, id).run();
    Stmt(db_, "DELETE FROM snapshots WHERE test_id = ?1").bind(1, id).run();
    Stmt(db_, "UPDATE tests SET status = 'queued', progress = 0, phase = '', eta_s = 0, started_at = NULL WHERE id = ?1")
        .bind(1, id)
        .run();
    tx.commit();
  });
}

void Store::set_progress(std::int64_t id, const lab::Progress& p) {
  return writing([&] {
    std::lock_guard lock(mutex_);
    Stmt(db_, "UPDATE tests SET progress = ?2, phase = ?3, eta_s = ?4 WHERE id = ?1 AND status = 'running'")
        .bind(1, id)
        .bind(2, p.fraction)
        .bind(3, p.phase)
        .bind(4, p.eta_s)
        .run();
  });
}

bool Store::delete_test(std::int64_t id) {
  return writing([&] {
    std::lock_guard lock(mutex_);
    Stmt(db_, "DELETE FROM tests WHERE id = ?1").bind(1, id).run();
    return sqlite3_changes(db_) > 0;
  });
}

std::vector<QueuedTest> Store::recover_queue() {
  std::vector<std::int64_t> interrupted;
  {
    std::lock_guard lock(mutex_);
    Stmt s(db_, "SELECT id FROM tests WHERE status = 'running'");
    while (s.step()) interrupted.push_back(s.int64(0));
  }
  for (auto id : interrupted) {
    requeue(id);
    add_event(id, "status", {{"id", id}, {"status", "queued"}, {"reason", "re-queued after restart"}});
  }
  std::lock_guard lock(mutex_);
  Stmt s(db_, "SELECT id, priority FROM tests WHERE status = 'queued' ORDER BY id");
  std::vector<QueuedTest> out;
  while (s.step()) out.push_back({s.int64(0), static_cast<int>(s.int64(1))});
  return out;
}

void Store::append_records(std::int64_t id, std::int64_t first_seq, const std::vector<lab::TriaxialRecord>& records) {
  return writing([&] {
    if (records.empty()) return;
    std::lock_guard lock(mutex_);
    Transaction tx(db_);
    Stmt insert(db_, "INSERT OR REPLACE INTO records (test_id, seq, data) VALUES (?1, ?2, ?3)");
    std::vector<double> values(lab::kRecordColumns.size());
    for (std::size_t i = 0; i < records.size(); ++i) {
      for (std::size_t k = 0; k < values.size(); ++k) values[k] = lab::column_value(records[i], k);
      insert.reset();
      insert.bind(1, id)
          .bind(2, first_seq + static_cast<std::int64_t>(i))
          .bind_blob(3, values.data(), values.size() * sizeof(double));
      insert.run();
    }
    tx.commit();
  });
}

std::vector<lab::TriaxialRecord> Store::records(std::int64_t id, std::int64_t since) {
  std::lock_guard lock(mutex_);
  Stmt s(db_, "SELECT data FROM records WHERE test_id = ?1 AND seq >= ?2 ORDER BY seq");
  s.bind(1, id).bind(2, since);
  std::vector<lab::TriaxialRecord> out;
  while (s.step()) {
    const std::string blob = s.blob(0);
    std::vector<double> values(lab::kRecordColumns.size(), 0.0);
    std::memcpy(values.data(), blob.data(), std::min(blob.size(), values.size() * sizeof(double)));
    lab::TriaxialRecord r;
    std::size_t k = 0;
#define VGL_SET(name) r.name = values[k++];
    VGL_RECORD_COLUMNS(VGL_SET)
#undef VGL_SET
    out.push_back(r);
  }
  return out;
}

void Store::add_snapshot(std::int64_t id, const lab::Snapshot& snapshot, const std::string& state) {
  return writing([&] {
    nlohmann::json fields = {"radius", "speed"};
    if (!snapshot.pore_pressure_pa.empty()) fields.push_back("pore_pressure");
    std::lock_guard lock(mutex_);
    // A snapshot taken again (a rerun) replaces the old one; its cached pictures go with it.
    Stmt(db_, "DELETE FROM snapshot_images WHERE test_id = ?1 AND idx = ?2").bind(1, id).bind(2, snapshot.index).run();
    Stmt(db_,
         "INSERT OR REPLACE INTO snapshots (test_id, idx, axial_strain, fields, vtk, stage, state) "
         "VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7)")
        .bind(1, id)
        .bind(2, snapshot.index)
        .bind(3, snapshot.axial_strain)
        .bind(4, fields.dump())
        .bind_blob(5, "", 0)
        .bind(6, snapshot.stage)
        .bind_blob(7, state.data(), state.size())
        .run();
  });
}

std::vector<SnapshotRow> Store::snapshots(std::int64_t id) {
  std::lock_guard lock(mutex_);
  Stmt s(db_, "SELECT idx, axial_strain, fields, stage, state IS NOT NULL FROM snapshots WHERE test_id = ?1 ORDER BY idx");
  s.bind(1, id);
  std::vector<SnapshotRow> out;
  while (s.step()) {
    SnapshotRow r;
    r.index = static_cast<int>(s.int64(0));
    r.axial_strain = s.real(1);
    const auto fields = s.json(2);
    if (fields.is_array())
      for (const auto& f : fields) r.fields.push_back(f.get<std::string>());
    r.stage = s.text(3);
    r.has_state = s.int64(4) != 0;
    out.push_back(r);
  }
  return out;
}

std::optional<std::string> Store::snapshot_vtk(std::int64_t id, int index) {
  std::lock_guard lock(mutex_);
  Stmt s(db_, "SELECT vtk FROM snapshots WHERE test_id = ?1 AND idx = ?2 AND state IS NULL");
  s.bind(1, id).bind(2, index);
  if (!s.step()) return std::nullopt;
  return s.blob(0);
}

std::optional<std::string> Store::snapshot_state(std::int64_t id, int index) {
  std::lock_guard lock(mutex_);
  Stmt s(db_, "SELECT state FROM snapshots WHERE test_id = ?1 AND idx = ?2 AND state IS NOT NULL");
  s.bind(1, id).bind(2, index);
  if (!s.step()) return std::nullopt;
  return s.blob(0);
}

std::optional<std::string> Store::snapshot_image(std::int64_t id, int index, const std::string& options) {
  std::lock_guard lock(mutex_);
  Stmt s(db_, "SELECT png FROM snapshot_images WHERE test_id = ?1 AND idx = ?2 AND options = ?3");
  s.bind(1, id).bind(2, index).bind(3, options);
  if (!s.step()) return std::nullopt;
  std::string png = s.blob(0);
  Stmt(db_, "UPDATE snapshot_images SET used_at = ?4 WHERE test_id = ?1 AND idx = ?2 AND options = ?3")
      .bind(1, id)
      .bind(2, index)
      .bind(3, options)
      .bind(4, now_s())
      .run();
  return png;
}

void Store::add_snapshot_image(std::int64_t id, int index, const std::string& options, const std::string& png,
                               std::size_t keep_bytes) {
  std::lock_guard lock(mutex_);
  Stmt(db_, "INSERT OR REPLACE INTO snapshot_images (test_id, idx, options, png, used_at) VALUES (?1, ?2, ?3, ?4, ?5)")
      .bind(1, id)
      .bind(2, index)
      .bind(3, options)
      .bind_blob(4, png.data(), png.size())
      .bind(5, now_s())
      .run();
  // Bounded: the least recently used pictures go once the cache holds more than keep_bytes.
  Stmt total(db_, "SELECT COALESCE(SUM(LENGTH(png)), 0) FROM snapshot_images");
  total.step();
  std::int64_t bytes = total.int64(0);
  if (bytes <= static_cast<std::int64_t>(keep_bytes)) return;
  Stmt oldest(db_, "SELECT test_id, idx, options, LENGTH(png) FROM snapshot_images ORDER BY used_at");
  std::vector<std::tuple<std::int64_t, std::int64_t, std::string>> drop;
  while (bytes > static_cast<std::int64_t>(keep_bytes) && oldest.step()) {
    drop.emplace_back(oldest.int64(0), oldest.int64(1), oldest.text(2));
    bytes -= oldest.int64(3);
  }
  for (const auto& [t, i, o] : drop)
    Stmt(db_, "DELETE FROM snapshot_images WHERE test_id = ?1 AND idx = ?2 AND options = ?3")
        .bind(1, t)
        .bind(2, i)
        .bind(3, o)
        .run();
}

std::int64_t Store::add_event(std::int64_t id, std::string_view kind, const nlohmann::json& data) {
  return writing([&] {
    std::lock_guard lock(mutex_);
    Stmt(db_, "INSERT INTO events (test_id, at, kind, data) VALUES (?1, ?2, ?3, ?4)")
        .bind(1, id)
        .bind(2, now_s())
        .bind(3, kind)
        .bind(4, data.dump())
        .run();
    return static_cast<std::int64_t>(sqlite3_last_insert_rowid(db_));
  });
}

std::vector<StoredEvent> Store::events_after(std::int64_t after, std::optional<std::int64_t> test, int limit) {
  std::lock_guard lock(mutex_);
  Stmt s(db_,
         "SELECT rowid, kind, data FROM events WHERE rowid > ?1 AND (?2 = 0 OR test_id = ?2) ORDER BY rowid LIMIT ?3");
  s.bind(1, after).bind(2, test.value_or(0)).bind(3, static_cast<std::int64_t>(limit));
  std::vector<StoredEvent> out;
  while (s.step()) out.push_back({s.int64(0), s.text(1), s.json(2)});
  return out;
}

std::vector<nlohmann::json> Store::running_progress() {
  std::lock_guard lock(mutex_);
  Stmt s(db_, "SELECT id, progress, phase, eta_s FROM tests WHERE status = 'running' ORDER BY id");
  std::vector<nlohmann::json> out;
  while (s.step())
    out.push_back({{"id", s.int64(0)},
                   {"status", "running"},
                   {"progress", s.real(1)},
                   {"phase", s.text(2)},
                   {"eta_s", s.real(3)}});
  return out;
}

std::int64_t Store::count_with_status(TestStatus status) {
  std::lock_guard lock(mutex_);
  Stmt s(db_, "SELECT COUNT(*) FROM tests WHERE status = ?1");
  s.bind(1, name_of(status));
  s.step();
  return s.int64(0);
}

double Store::recent_particle_steps_per_s() {
  std::lock_guard lock(mutex_);
  Stmt s(db_, "SELECT cost FROM tests WHERE status = 'done' AND cost IS NOT NULL ORDER BY finished_at DESC LIMIT 10");
  double sum = 0;
  int n = 0;
  while (s.step()) {
    const auto cost = s.json(0);
    if (cost.is_object() && cost.contains("particle_steps_per_s") && cost["particle_steps_per_s"].is_number()) {
      sum += cost["particle_steps_per_s"].get<double>();
      ++n;
    }
  }
  return n ? sum / n : 0.0;
}

std::vector<double> Store::recent_estimate_ratios(int limit) {
  std::lock_guard lock(mutex_);
  Stmt s(db_,
         "SELECT estimated_s, cost FROM tests WHERE status = 'done' AND cost IS NOT NULL AND estimated_s > 0 "
         "ORDER BY finished_at DESC LIMIT ?");
  s.bind(1, static_cast<std::int64_t>(limit));
  std::vector<double> out;
  while (s.step()) {
    // Over the run's own up-front estimate for the work it did, not the queued estimate: that
    // one carries the calibration of its day (dividing by it would undo the calibration every
    // other round) and all of a cyclic test's cycles (one stopped at liquefaction ran fewer).
    double estimated = s.real(0);
    const auto cost = s.json(1);
    if (!cost.is_object() || !cost.contains("wall_s") || !cost["wall_s"].is_number()) continue;
    if (const auto e = cost.find("estimate"); e != cost.end() && e->is_object()) {
      const auto own = e->contains("seconds_for_work_done") ? e->find("seconds_for_work_done") : e->find("seconds");
      if (own != e->end() && own->is_number()) estimated = own->get<double>();
    }
    if (estimated > 0) out.push_back(cost["wall_s"].get<double>() / estimated);
  }
  return out;
}

void Store::insert_sweep(std::int64_t id, const nlohmann::json& axes, const nlohmann::json& labels) {
  std::lock_guard lock(mutex_);
  Stmt(db_, "INSERT INTO sweeps (id, axes, labels, created_at) VALUES (?1, ?2, ?3, ?4)")
      .bind(1, id)
      .bind(2, axes.dump())
      .bind(3, labels.dump())
      .bind(4, now_s())
      .run();
}

std::optional<SweepRow> Store::sweep(std::int64_t id) {
  std::lock_guard lock(mutex_);
  Stmt s(db_, "SELECT axes, labels, created_at FROM sweeps WHERE id = ?1");
  s.bind(1, id);
  if (!s.step()) return std::nullopt;
  return SweepRow{id, s.json(0), s.json(1), s.real(2)};
}

}  // namespace vgl::server
