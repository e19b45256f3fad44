#include "service/internal/job_store.h"

#include <sqlite3.h>

#include <mutex>

#include "core/time.h"

namespace m23 {
namespace {

// 2: slurm_job_id (serve --executor slurm). A version-1 database gains the column on opening.
constexpr int kSchemaVersion = 2;

constexpr const char* kSchema = R"sql(
CREATE TABLE IF NOT EXISTS jobs (
  id INTEGER PRIMARY KEY AUTOINCREMENT,
  session TEXT NOT NULL,
  session_dir TEXT NOT NULL,
  steps TEXT NOT NULL,
  params TEXT NOT NULL,
  state TEXT NOT NULL,
  cancel_requested INTEGER NOT NULL DEFAULT 0,
  attempts INTEGER NOT NULL DEFAULT 0,
  progress_step TEXT NOT NULL DEFAULT '',
  progress_index INTEGER NOT NULL DEFAULT 0,
  progress_count INTEGER NOT NULL DEFAULT 0,
  run_dir TEXT NOT NULL DEFAULT '',
  result TEXT NOT NULL DEFAULT 'null',
  message TEXT NOT NULL DEFAULT '',
  exit_code INTEGER,
  created_time TEXT NOT NULL,
  started_time TEXT NOT NULL DEFAULT '',
  finished_time TEXT NOT NULL DEFAULT '',
  slurm_job_id TEXT NOT NULL DEFAULT ''
);
CREATE INDEX IF NOT EXISTS jobs_by_state ON jobs (state, id);
)sql";

constexpr const char* kColumns =
    "id, session, session_dir, steps, params, state, cancel_requested, attempts, progress_step, progress_index, "
    "progress_count, run_dir, result, message, exit_code, created_time, started_time, finished_time, slurm_job_id";

struct DbCloser {
  void operator()(sqlite3* db) const { sqlite3_close_v2(db); }
};
using DbHandle = std::unique_ptr<sqlite3, DbCloser>;

struct StatementFinalizer {
  void operator()(sqlite3_stmt* statement) const { sqlite3_finalize(statement); }
};

// The one place SQLite's return codes become a Status.
Status SqliteStatus(sqlite3* db, int code, const std::string& what) {
  if (code == SQLITE_OK || code == SQLITE_DONE || code == SQLITE_ROW) return Status::Ok();
  const std::string file = db && sqlite3_db_filename(db, "main") ? sqlite3_db_filename(db, "main") : "job database";
  return IoError(file + ": " + what + ": " + (db ? sqlite3_errmsg(db) : sqlite3_errstr(code)));
}

// A prepared statement with its bindings; finalised when destroyed.
class Statement {
 public:
  Statement(sqlite3* db, const std::string& sql) : db_(db) {
    sqlite3_stmt* raw = nullptr;
    prepare_code_ = sqlite3_prepare_v2(db, sql.c_str(), -1, &raw, nullptr);
    statement_.reset(raw);
    sql_ = sql;
  }
  Statement& Bind(int index, int64_t value) {
    Record(sqlite3_bind_int64(statement_.get(), index, value));
    return *this;
  }
  Statement& Bind(int index, const std::string& value) {
    Record(sqlite3_bind_text(statement_.get(), index, value.data(), static_cast<int>(value.size()), SQLITE_TRANSIENT));
    return *this;
  }
  Statement& Bind(int index, std::optional<int> value) {
    Record(value ? sqlite3_bind_int64(statement_.get(), index, *value) : sqlite3_bind_null(statement_.get(), index));
    return *this;
  }
  /// Steps once: true with a row, false when done.
  StatusOr<bool> Step() {
    if (prepare_code_ != SQLITE_OK) return SqliteStatus(db_, prepare_code_, "preparing '" + sql_ + "'");
    if (bind_code_ != SQLITE_OK) return SqliteStatus(db_, bind_code_, "binding a value of '" + sql_ + "'");
    const int code = sqlite3_step(statement_.get());
    M23_RETURN_IF_ERROR(SqliteStatus(db_, code, "running '" + sql_ + "'"));
    return code == SQLITE_ROW;
  }
  Status Run() { return Step().status(); }
  int64_t Int(int column) const { return sqlite3_column_int64(statement_.get(), column); }
  bool IsNull(int column) const { return sqlite3_column_type(statement_.get(), column) == SQLITE_NULL; }
  std::string Text(int column) const {
    const auto* text = reinterpret_cast<const char*>(sqlite3_column_text(statement_.get(), column));
    return text ? std::string(text, static_cast<size_t>(sqlite3_column_bytes(statement_.get(), column))) : "";
  }

 private:
  void Record(int code) {
    if (bind_code_ == SQLITE_OK) bind_code_ = code;
  }
  sqlite3* db_;
  std::unique_ptr<sqlite3_stmt, StatementFinalizer> statement_;
  std::string sql_;
  int prepare_code_ = SQLITE_OK;
  int bind_code_ = SQLITE_OK;
};

Status Exec(sqlite3* db, const std::string& sql) {
  char* error = nullptr;
  const int code = sqlite3_exec(db, sql.c_str(), nullptr, nullptr, &error);
  const std::string message = error ? error : "";
  sqlite3_free(error);
  if (code == SQLITE_OK) return Status::Ok();
  return SqliteStatus(db, code, "running '" + sql.substr(0, 60) + "'").WithContext(message);
}

// A job from a row selected with kColumns. The stored JSON was written by us; a row that does
// not parse is corruption, reported as such.
StatusOr<Job> ReadJob(const Statement& row) {
  Job job;
  job.id = row.Int(0);
  job.session = row.Text(1);
  job.session_dir = row.Text(2);
  const std::string context = "job database: job " + std::to_string(job.id);
  try {
    job.steps = Json::parse(row.Text(3)).get<std::vector<std::string>>();
    job.params = Json::parse(row.Text(4));
    job.result = Json::parse(row.Text(12));
  } catch (const Json::exception& e) {
    return InvalidInput(context + ": corrupted JSON column (" + e.what() + ")");
  }
  M23_ASSIGN_OR_RETURN(job.state, ParseJobState(row.Text(5)));
  job.cancel_requested = row.Int(6) != 0;
  job.attempts = static_cast<int>(row.Int(7));
  job.progress = {row.Text(8), static_cast<int>(row.Int(9)), static_cast<int>(row.Int(10))};
  job.run_dir = row.Text(11);
  job.message = row.Text(13);
  if (!row.IsNull(14)) job.exit_code = static_cast<int>(row.Int(14));
  job.created_time = row.Text(15);
  job.started_time = row.Text(16);
  job.finished_time = row.Text(17);
  job.slurm_job_id = row.Text(18);
  return job;
}

}  // namespace

struct JobStore::Impl {
  DbHandle db;
  std::mutex mutex;

  StatusOr<Job> GetLocked(int64_t id) {
    Statement select(db.get(), std::string("SELECT ") + kColumns + " FROM jobs WHERE id = ?");
    select.Bind(1, id);
    M23_ASSIGN_OR_RETURN(const bool found, select.Step());
    if (!found) return NotFound("no job " + std::to_string(id));
    return ReadJob(select);
  }

  // Runs `body` inside one transaction (IMMEDIATE: the write lock is taken up front).
  template <typename F>
  auto Transaction(F&& body) -> decltype(body()) {
    M23_RETURN_IF_ERROR(Exec(db.get(), "BEGIN IMMEDIATE"));
    auto result = body();
    if (result.ok()) {
      const Status commit = Exec(db.get(), "COMMIT");
      if (!commit.ok()) {
        (void)Exec(db.get(), "ROLLBACK");
        return commit;
      }
    } else {
      (void)Exec(db.get(), "ROLLBACK");
    }
    return result;
  }
};

JobStore::JobStore(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
JobStore::~JobStore() = default;

StatusOr<std::unique_ptr<JobStore>> JobStore::Open(const std::filesystem::path& path) {
  sqlite3* raw = nullptr;
  const int code =
      sqlite3_open_v2(path.c_str(), &raw, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_FULLMUTEX, nullptr);
  DbHandle db(raw);
  if (code != SQLITE_OK) {
    return IoError(path.string() + ": cannot open the job database: " + (raw ? sqlite3_errmsg(raw) : "out of memory"));
  }
  sqlite3_busy_timeout(db.get(), 5000);
  M23_RETURN_IF_ERROR(Exec(db.get(), "PRAGMA journal_mode = WAL"));
  M23_RETURN_IF_ERROR(Exec(db.get(), "PRAGMA synchronous = FULL"));
  Statement version(db.get(), "PRAGMA user_version");
  M23_ASSIGN_OR_RETURN(const bool has_version, version.Step());
  const int64_t user_version = has_version ? version.Int(0) : 0;
  if (user_version == 1) {
    M23_RETURN_IF_ERROR(Exec(db.get(), "ALTER TABLE jobs ADD COLUMN slurm_job_id TEXT NOT NULL DEFAULT ''"));
  } else if (user_version != 0 && user_version != kSchemaVersion) {
    return InvalidInput(path.string() + ": job database of schema version " + std::to_string(user_version) +
                        " (this merge23d reads version " + std::to_string(kSchemaVersion) + ")");
  }
  M23_RETURN_IF_ERROR(Exec(db.get(), kSchema));
  M23_RETURN_IF_ERROR(Exec(db.get(), "PRAGMA user_version = " + std::to_string(kSchemaVersion)));
  auto impl = std::make_unique<Impl>();
  impl->db = std::move(db);
  return std::unique_ptr<JobStore>(new JobStore(std::move(impl)));
}

StatusOr<Job> JobStore::Insert(const JobRequest& request, const std::string& session_dir) {
  std::lock_guard lock(impl_->mutex);
  Statement insert(impl_->db.get(),
                   "INSERT INTO jobs (session, session_dir, steps, params, state, created_time) "
                   "VALUES (?, ?, ?, ?, 'queued', ?)");
  insert.Bind(1, request.session)
      .Bind(2, session_dir)
      .Bind(3, DumpJson(Json(request.steps)))
      .Bind(4, DumpJson(request.params))
      .Bind(5, UtcTimestampNow());
  M23_RETURN_IF_ERROR(insert.Run());
  return impl_->GetLocked(sqlite3_last_insert_rowid(impl_->db.get()));
}

StatusOr<Job> JobStore::Get(int64_t id) {
  std::lock_guard lock(impl_->mutex);
  return impl_->GetLocked(id);
}

StatusOr<std::vector<Job>> JobStore::List() {
  std::lock_guard lock(impl_->mutex);
  Statement select(impl_->db.get(), std::string("SELECT ") + kColumns + " FROM jobs ORDER BY id DESC");
  std::vector<Job> jobs;
  while (true) {
    M23_ASSIGN_OR_RETURN(const bool row, select.Step());
    if (!row) break;
    M23_ASSIGN_OR_RETURN(Job job, ReadJob(select));
    jobs.push_back(std::move(job));
  }
  return jobs;
}

StatusOr<std::optional<Job>> JobStore::ClaimNext(const std::set<std::string>& busy_session_dirs) {
  std::lock_guard lock(impl_->mutex);
  return impl_->Transaction([&]() -> StatusOr<std::optional<Job>> {
    Statement select(impl_->db.get(), "SELECT id, session_dir FROM jobs WHERE state = 'queued' ORDER BY id");
    std::optional<int64_t> chosen;
    while (!chosen) {
      M23_ASSIGN_OR_RETURN(const bool row, select.Step());
      if (!row) return std::optional<Job>();
      if (!busy_session_dirs.contains(select.Text(1))) chosen = select.Int(0);
    }
    Statement update(impl_->db.get(),
                     "UPDATE jobs SET state = 'running', attempts = attempts + 1, started_time = ?, "
                     "progress_step = '', progress_index = 0, progress_count = 0, message = '' WHERE id = ?");
    update.Bind(1, UtcTimestampNow()).Bind(2, *chosen);
    M23_RETURN_IF_ERROR(update.Run());
    M23_ASSIGN_OR_RETURN(Job job, impl_->GetLocked(*chosen));
    return std::optional<Job>(std::move(job));
  });
}

Status JobStore::SetProgress(int64_t id, const JobProgress& progress) {
  std::lock_guard lock(impl_->mutex);
  Statement update(impl_->db.get(),
                   "UPDATE jobs SET progress_step = ?, progress_index = ?, progress_count = ? WHERE id = ?");
  update.Bind(1, progress.step).Bind(2, int64_t{progress.index}).Bind(3, int64_t{progress.count}).Bind(4, id);
  return update.Run();
}

Status JobStore::SetRunDir(int64_t id, const std::string& run_dir) {
  std::lock_guard lock(impl_->mutex);
  Statement update(impl_->db.get(), "UPDATE jobs SET run_dir = ? WHERE id = ?");
  update.Bind(1, run_dir).Bind(2, id);
  return update.Run();
}

Status JobStore::SetSlurmJob(int64_t id, const std::string& slurm_job_id) {
  std::lock_guard lock(impl_->mutex);
  Statement update(impl_->db.get(), "UPDATE jobs SET slurm_job_id = ? WHERE id = ?");
  update.Bind(1, slurm_job_id).Bind(2, id);
  return update.Run();
}

Status JobStore::Finish(int64_t id, JobState state, const std::string& message, std::optional<int> exit_code,
                        const Json& result) {
  M23_CHECK(state != JobState::kRunning) << "Finish() with state running";
  std::lock_guard lock(impl_->mutex);
  Statement update(impl_->db.get(),
                   "UPDATE jobs SET state = ?, message = ?, exit_code = ?, result = ?, finished_time = ?, "
                   "cancel_requested = 0 WHERE id = ?");
  update.Bind(1, std::string(JobStateName(state)))
      .Bind(2, message)
      .Bind(3, exit_code)
      .Bind(4, DumpJson(result))
      .Bind(5, state == JobState::kQueued ? std::string() : UtcTimestampNow())
      .Bind(6, id);
  return update.Run();
}

StatusOr<Job> JobStore::RequestCancel(int64_t id) {
  std::lock_guard lock(impl_->mutex);
  return impl_->Transaction([&]() -> StatusOr<Job> {
    M23_ASSIGN_OR_RETURN(const Job job, impl_->GetLocked(id));
    if (job.state == JobState::kQueued) {
      Statement update(impl_->db.get(),
                       "UPDATE jobs SET state = 'cancelled', message = 'cancelled before it ran', finished_time = ? "
                       "WHERE id = ?");
      update.Bind(1, UtcTimestampNow()).Bind(2, id);
      M23_RETURN_IF_ERROR(update.Run());
    } else if (job.state == JobState::kRunning) {
      Statement update(impl_->db.get(), "UPDATE jobs SET cancel_requested = 1 WHERE id = ?");
      update.Bind(1, id);
      M23_RETURN_IF_ERROR(update.Run());
    }
    return impl_->GetLocked(id);
  });
}

StatusOr<int> JobStore::RecoverInterrupted() {
  std::lock_guard lock(impl_->mutex);
  return impl_->Transaction([&]() -> StatusOr<int> {
    Statement cancel(impl_->db.get(),
                     "UPDATE jobs SET state = 'cancelled', cancel_requested = 0, finished_time = ?, "
                     "message = 'cancelled (the service stopped while the processor was being stopped)' "
                     "WHERE state = 'running' AND cancel_requested != 0 AND slurm_job_id = ''");
    cancel.Bind(1, UtcTimestampNow());
    M23_RETURN_IF_ERROR(cancel.Run());
    M23_RETURN_IF_ERROR(Exec(impl_->db.get(),
                             "UPDATE jobs SET state = 'queued', message = 'queued again: the service stopped while "
                             "it ran' WHERE state = 'running'"));
    return sqlite3_changes(impl_->db.get());
  });
}

}  // namespace m23
