// Eigen (through server.h -> service.h) comes before httplib.h: <resolv.h> defines a `_res` macro
// that breaks Eigen headers included after it.
#include "web/server.h"

#include "web/jobs/batch.h"

#include <httplib.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cerrno>
#include <cmath>
#include <condition_variable>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <fcntl.h>
#include <filesystem>
#include <fstream>
#include <map>
#include <mutex>
#include <sstream>
#include <thread>
#include <unistd.h>

#include "core/error.h"
#include "web/api_error.h"
#include "web/render/frames.h"
#include "web/render/render.h"
#include "web/jobs/studies.h"

#ifndef KNEESIM_UI_DIR
#define KNEESIM_UI_DIR ""
#endif

namespace kneesim::web {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

constexpr size_t kMaxUiBytes = 64u << 20;  // refuse to load a UI folder larger than this

struct StaticFile {
  std::string content;
  std::string mime;
};

std::string MimeOf(const fs::path& p) {
  std::string ext = p.extension().string();
  for (auto& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  static const std::map<std::string, std::string> kTypes = {
      {".html", "text/html; charset=utf-8"}, {".htm", "text/html; charset=utf-8"}, {".js", "text/javascript; charset=utf-8"},
      {".mjs", "text/javascript; charset=utf-8"}, {".css", "text/css; charset=utf-8"}, {".json", "application/json"},
      {".map", "application/json"}, {".png", "image/png"}, {".jpg", "image/jpeg"}, {".svg", "image/svg+xml"},
      {".ico", "image/x-icon"}, {".txt", "text/plain; charset=utf-8"}, {".woff2", "font/woff2"}};
  auto it = kTypes.find(ext);
  return it == kTypes.end() ? "" : it->second;
}

// Every regular file of the folder with a known type, by URL path ("/index.html"). Symbolic links
// are not followed; nothing else can be served.
std::map<std::string, StaticFile> LoadUi(const std::string& dir) {
  std::map<std::string, StaticFile> files;
  std::error_code ec;
  if (dir.empty() || !fs::is_directory(dir, ec))
    throw InputError("ui", "'" + dir + "' is not a folder (the UI files; build the kneesim_web_ui target or pass --ui)");
  size_t total = 0;
  for (auto it = fs::recursive_directory_iterator(dir, fs::directory_options::none, ec);
       !ec && it != fs::recursive_directory_iterator(); it.increment(ec)) {
    const std::string name = it->path().filename().string();
    if (it->is_directory() && (name == "node_modules" || name.front() == '.')) {
      it.disable_recursion_pending();  // npm's tree and hidden folders are not part of the UI
      continue;
    }
    if (it->is_symlink() || !it->is_regular_file() || name.front() == '.' || name.rfind("package", 0) == 0) continue;
    const std::string mime = MimeOf(it->path());
    if (mime.empty()) continue;
    std::ifstream in(it->path(), std::ios::binary);
    std::ostringstream ss;
    ss << in.rdbuf();
    total += ss.str().size();
    if (total > kMaxUiBytes) throw InputError("ui", "'" + dir + "' holds more than 64 MiB of files");
    files["/" + fs::relative(it->path(), dir).generic_string()] = {ss.str(), mime};
  }
  if (!files.count("/index.html")) throw InputError("ui", "'" + dir + "' has no index.html");
  return files;
}

void SendJson(httplib::Response& res, const std::string& body, int status = 200) {
  res.status = status;
  res.set_header("Cache-Control", "no-store");
  res.set_content(body, "application/json");
}

void SendError(httplib::Response& res, int status, const std::string& code, const std::string& message,
               const std::string& field) {
  SendJson(res, ErrorJson(code, message, field).dump(), status);
}

// Runs a handler, turning its exceptions into the API's error responses.
template <class F>
void Guard(httplib::Response& res, F&& f) {
  try {
    f();
  } catch (const ApiError& e) {
    SendError(res, e.status(), e.code(), e.what(), e.field());
  } catch (const InputError& e) {  // the status of its code (404 not_found, 422 unusable, ...)
    SendError(res, StatusOf(e), e.code(), e.what(), e.field());
  } catch (const std::exception& e) {
    std::fprintf(stderr, "kneesim serve: internal error: %s\n", e.what());
    SendError(res, 500, "internal", std::string("internal error: ") + e.what(), "");
  }
}

json ParseJsonBody(const httplib::Request& req, size_t limit) {
  if (req.body.size() > limit)
    throw ApiError(413, "payload_too_large", "",
                   "request body of " + std::to_string(req.body.size()) + " bytes exceeds the limit of " + std::to_string(limit) +
                       " bytes");
  if (req.body.find_first_not_of(" \t\r\n") == std::string::npos) return json::object();
  try {
    return json::parse(req.body);
  } catch (const json::exception& e) {  // parse_error, or out_of_range for a number like 1e999
    throw ApiError(400, "malformed_json", "", std::string("the body is not valid JSON (NaN and Infinity are not JSON): ") + e.what());
  }
}

// A query parameter as a number in [min, max], or fallback when absent.
double QueryNumber(const httplib::Request& req, const char* key, double fallback, double min, double max, const char* unit) {
  if (!req.has_param(key)) return fallback;
  const std::string s = req.get_param_value(key);
  char* end = nullptr;
  const double v = std::strtod(s.c_str(), &end);
  if (s.empty() || end != s.c_str() + s.size())
    throw ApiError(400, "wrong_type", key, "'" + s + "' is not a number" + (*unit ? std::string(" in ") + unit : ""));
  if (!std::isfinite(v)) throw ApiError(400, "not_finite", key, "must be a finite number");
  if (v < min || v > max)
    throw ApiError(400, "out_of_range", key,
                   FormatNumber(v) + " is outside the allowed range [" + FormatNumber(min) + ", " + FormatNumber(max) + "] " + unit);
  return v;
}

// GL contexts for the rendering threads: a thread takes one for a frame or a whole stream and
// gives it back; at most one per worker thread is ever created.
class RendererPool {
 public:
  struct Slot {
    FrameRenderer renderer;
    JpegEncoder jpeg;
  };
  class Lease {
   public:
    Lease(RendererPool* pool, std::unique_ptr<Slot> s) : pool_(pool), slot_(std::move(s)) {}
    Lease(Lease&&) = default;
    ~Lease() {
      if (slot_) pool_->Give(std::move(slot_));
    }
    Slot* operator->() { return slot_.get(); }

   private:
    RendererPool* pool_;
    std::unique_ptr<Slot> slot_;
  };
  Lease Take() {
    {
      std::lock_guard<std::mutex> lock(mu_);
      if (!free_.empty()) {
        auto s = std::move(free_.back());
        free_.pop_back();
        return Lease(this, std::move(s));
      }
    }
    return Lease(this, std::make_unique<Slot>());
  }

 private:
  void Give(std::unique_ptr<Slot> s) {
    std::lock_guard<std::mutex> lock(mu_);
    free_.push_back(std::move(s));
  }
  std::mutex mu_;
  std::vector<std::unique_ptr<Slot>> free_;
};

struct FrameSize {
  int width, height;
};
FrameSize QuerySize(const httplib::Request& req) {
  return {static_cast<int>(QueryNumber(req, "width", 640, 16, 1920, "px")),
          static_cast<int>(QueryNumber(req, "height", 360, 16, 1080, "px"))};
}

// The request log of ServerOptions::access_log: one line per request, written with a single
// write(2) under a lock (O_APPEND for a file), so lines never interleave, also with other
// processes appending to the same file. A request is timed from the pre-routing handler (its
// head is read) to the logger (its response is written, a stream's last frame included), on the
// HTTP thread that serves it, which is how the two are matched.
class AccessLog {
 public:
  static constexpr size_t kMaxTargetChars = 200;  // longer request targets are cut, ending in "..."

  explicit AccessLog(const std::string& target) {
    if (target == "-") return;  // fd_ stays stderr
    fd_ = ::open(target.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
    if (fd_ < 0)
      throw InputError("access_log", "cannot open '" + target + "' for appending: " + std::strerror(errno));
    owns_fd_ = true;
  }
  ~AccessLog() {
    if (owns_fd_) ::close(fd_);
  }
  AccessLog(const AccessLog&) = delete;
  AccessLog& operator=(const AccessLog&) = delete;

  // The calling thread's request starts now.
  void Begin(const httplib::Request& req) {
    std::lock_guard<std::mutex> lock(mu_);
    pending_[std::this_thread::get_id()] = {&req, std::chrono::steady_clock::now(), std::chrono::system_clock::now(), 0};
  }
  // Body bytes the calling thread's request streamed (chunked responses have no body string).
  void AddStreamed(size_t bytes) {
    std::lock_guard<std::mutex> lock(mu_);
    auto it = pending_.find(std::this_thread::get_id());
    if (it != pending_.end()) it->second.streamed_bytes += bytes;
  }
  // Writes the line of the calling thread's request, now answered:
  // time (ISO 8601 UTC, ms) remote method target status body_bytes duration_ms.
  void End(const httplib::Request& req, const httplib::Response& res) {
    const auto now = std::chrono::steady_clock::now();
    Pending p{&req, now, std::chrono::system_clock::now(), 0};
    std::lock_guard<std::mutex> lock(mu_);
    auto it = pending_.find(std::this_thread::get_id());
    // Requests httplib refuses before routing (malformed request line, URI too long) have no
    // Begin: they are logged at 0 ms.
    if (it != pending_.end() && it->second.req == &req) p = it->second;
    if (it != pending_.end()) pending_.erase(it);
    const double duration_ms = std::chrono::duration<double, std::milli>(now - p.start).count();
    const size_t bytes = res.body.empty() ? std::max(p.streamed_bytes, res.content_length_) : res.body.size();
    char tail[96];
    std::snprintf(tail, sizeof tail, " %d %zu %.3f\n", res.status, bytes, duration_ms);
    const std::string line = Iso8601Utc(p.wall) + ' ' + Field(req.remote_addr, 64) + ' ' + Field(req.method, 16) + ' ' +
                             Field(req.target, kMaxTargetChars) + tail;
    for (size_t done = 0; done < line.size();) {
      const ssize_t n = ::write(fd_, line.data() + done, line.size() - done);
      if (n < 0 && errno == EINTR) continue;
      if (n <= 0) break;  // a full disk or a closed stderr must not stop the server
      done += static_cast<size_t>(n);
    }
  }

 private:
  struct Pending {
    const httplib::Request* req;  // tells a request from an earlier one on the same thread
    std::chrono::steady_clock::time_point start;
    std::chrono::system_clock::time_point wall;
    size_t streamed_bytes;
  };

  static std::string Iso8601Utc(std::chrono::system_clock::time_point t) {
    const auto ms = std::chrono::duration_cast<std::chrono::milliseconds>(t.time_since_epoch()).count();
    const std::time_t secs = static_cast<std::time_t>(ms / 1000);
    std::tm tm{};
    gmtime_r(&secs, &tm);
    char buf[40];
    const size_t n = std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%S", &tm);
    std::snprintf(buf + n, sizeof buf - n, ".%03dZ", static_cast<int>(ms % 1000));
    return buf;
  }
  // One token without spaces: a byte outside printable ASCII becomes %XX (a request target
  // arrives percent-encoded already); "-" when empty; cut after max_chars, ending in "...".
  static std::string Field(const std::string& v, size_t max_chars) {
    if (v.empty()) return "-";
    std::string out;
    size_t i = 0;
    for (; i < v.size() && out.size() < max_chars; ++i) {
      const auto c = static_cast<unsigned char>(v[i]);
      if (c > 0x20 && c < 0x7F) {
        out += static_cast<char>(c);
      } else {
        char hex[4];
        std::snprintf(hex, sizeof hex, "%%%02X", c);
        out += hex;
      }
    }
    if (i < v.size()) out += "...";
    return out;
  }

  std::mutex mu_;
  std::map<std::thread::id, Pending> pending_;
  int fd_ = STDERR_FILENO;
  bool owns_fd_ = false;
};

}  // namespace

std::string DefaultUiDir() { return KNEESIM_UI_DIR; }

struct Server::Impl {
  ServerOptions opt;
  Service service;
  std::map<std::string, StaticFile> files;
  std::unique_ptr<AccessLog> access_log;  // when opt.access_log is set; outlives http's threads
  httplib::Server http;
  RendererPool renderers;
  std::atomic<int> streams{0};
  std::atomic<bool> stopping{false};
  std::mutex stop_mu;
  std::condition_variable stop_cv;
  int port = 0;
  std::unique_ptr<JobStore> job_store;  // batch jobs (when opt.db_path is set)
  std::unique_ptr<JobManager> jobs;
  std::unique_ptr<StudyManager> studies;  // what-if studies, on the same job queue

  explicit Impl(ServerOptions o)
      : opt(std::move(o)), service(opt.service), files(LoadUi(opt.ui_dir.empty() ? DefaultUiDir() : opt.ui_dir)) {
    if (!opt.access_log.empty()) access_log = std::make_unique<AccessLog>(opt.access_log);
    if (!opt.db_path.empty()) {
      job_store = std::make_unique<JobStore>(opt.db_path);
      jobs = std::make_unique<JobManager>(
          *job_store, [this](const json& b) { return service.Validate(b); },
          [this](const json& b) { return service.RunRecordOf(b); }, opt.job_workers);
      studies = std::make_unique<StudyManager>(*jobs, [this](const json& spec) { return PlanStudy(spec, service.simulator()); });
    }
    Routes();
  }

  // Batch jobs: specs in, runs on the job workers (never on these HTTP threads), results from SQLite.
  void JobRoutes() {
    auto id_of = [](const httplib::Request& req) -> int64_t {
      try {
        return std::stoll(req.matches[1]);
      } catch (const std::exception&) {
        throw ApiError(404, "not_found", "job_id", "no job '" + std::string(req.matches[1]) + "'");
      }
    };
    http.Post("/api/jobs", [this](const httplib::Request& req, httplib::Response& res) {
      Guard(res, [&] { SendJson(res, jobs->Submit(ParseJsonBody(req, opt.max_json_bytes)).dump(), 202); });
    });
    http.Get("/api/jobs", [this](const httplib::Request&, httplib::Response& res) {
      Guard(res, [&] { SendJson(res, jobs->List().dump()); });
    });
    http.Get(R"(/api/jobs/(\d+))", [this, id_of](const httplib::Request& req, httplib::Response& res) {
      Guard(res, [&] { SendJson(res, jobs->Get(id_of(req)).dump()); });
    });
    http.Get(R"(/api/jobs/(\d+)/results\.json)", [this, id_of](const httplib::Request& req, httplib::Response& res) {
      Guard(res, [&] { SendJson(res, json{{"results", jobs->Results(id_of(req))}}.dump()); });
    });
    http.Get(R"(/api/jobs/(\d+)/results\.csv)", [this, id_of](const httplib::Request& req, httplib::Response& res) {
      Guard(res, [&] {
        res.set_header("Cache-Control", "no-store");
        res.set_content(BatchResultsCsv(jobs->Results(id_of(req))), "text/csv");
      });
    });
    http.Delete(R"(/api/jobs/(\d+))", [this, id_of](const httplib::Request& req, httplib::Response& res) {
      Guard(res, [&] { SendJson(res, jobs->Cancel(id_of(req)).dump()); });
    });
  }

  // What-if studies (physics/study.h): planned now, run on the job workers, results aggregated from
  // the stored runs at every GET (the per-run rows only with ?rows=1, paged by offset and limit).
  void StudyRoutes() {
    auto id_of = [](const httplib::Request& req) -> int64_t {
      try {
        return std::stoll(req.matches[1]);
      } catch (const std::exception&) {
        throw ApiError(404, "not_found", "study_id", "no study '" + std::string(req.matches[1]) + "'");
      }
    };
    http.Post("/api/studies", [this](const httplib::Request& req, httplib::Response& res) {
      Guard(res, [&] { SendJson(res, studies->Submit(ParseJsonBody(req, opt.max_json_bytes)).dump(), 202); });
    });
    http.Get("/api/studies", [this](const httplib::Request&, httplib::Response& res) {
      Guard(res, [&] { SendJson(res, studies->List().dump()); });
    });
    http.Get(R"(/api/studies/(\d+))", [this, id_of](const httplib::Request& req, httplib::Response& res) {
      Guard(res, [&] {
        const bool rows = QueryNumber(req, "rows", 0, 0, 1, "") > 0;
        const auto offset = static_cast<size_t>(QueryNumber(req, "offset", 0, 0, 1e9, "runs"));
        const auto limit = static_cast<size_t>(QueryNumber(req, "limit", 100, 1, 10000, "runs"));
        SendJson(res, studies->Get(id_of(req), rows, offset, limit).dump());
      });
    });
    http.Get(R"(/api/studies/(\d+)/results\.csv)", [this, id_of](const httplib::Request& req, httplib::Response& res) {
      Guard(res, [&] {
        res.set_header("Cache-Control", "no-store");
        res.set_content(studies->RowsCsv(id_of(req)), "text/csv");
      });
    });
    http.Delete(R"(/api/studies/(\d+))", [this, id_of](const httplib::Request& req, httplib::Response& res) {
      Guard(res, [&] { SendJson(res, studies->Cancel(id_of(req)).dump()); });
    });
  }

  json Limits() const {
    return {{"max_json_bytes", opt.max_json_bytes}, {"max_upload_bytes", opt.max_upload_bytes}, {"max_streams", opt.max_streams}};
  }

  void Routes() {
    const int threads = std::max(2, opt.threads);
    http.new_task_queue = [threads] { return new httplib::ThreadPool(static_cast<size_t>(threads)); };
    http.set_tcp_nodelay(true);  // without it each keep-alive request stalls ~26 ms
    // SO_REUSEADDR only: httplib's default also sets SO_REUSEPORT, which lets a second server
    // silently share the port instead of failing to bind.
    http.set_socket_options([](socket_t sock) {
      int yes = 1;
      setsockopt(sock, SOL_SOCKET, SO_REUSEADDR, reinterpret_cast<const void*>(&yes), sizeof(yes));
    });
    http.set_keep_alive_max_count(10000);
    http.set_payload_max_length(std::max(opt.max_upload_bytes, opt.max_json_bytes));
    http.set_read_timeout(10);
    http.set_write_timeout(10);
    if (access_log) {
      http.set_pre_routing_handler([this](const httplib::Request& req, httplib::Response&) {
        access_log->Begin(req);
        return httplib::Server::HandlerResponse::Unhandled;
      });
      http.set_logger([this](const httplib::Request& req, const httplib::Response& res) { access_log->End(req, res); });
    }

    http.set_exception_handler([](const httplib::Request&, httplib::Response& res, std::exception_ptr ep) {
      std::string what = "unknown exception";
      try {
        if (ep) std::rethrow_exception(ep);
      } catch (const std::exception& e) {
        what = e.what();
      } catch (...) {
      }
      std::fprintf(stderr, "kneesim serve: internal error: %s\n", what.c_str());
      SendError(res, 500, "internal", "internal error: " + what, "");
    });
    // Statuses httplib sets itself (404 no route, 413 over the payload limit, 400 unparsable
    // request) get the API's error body too.
    http.set_error_handler(httplib::Server::HandlerWithResponse([this](const httplib::Request& req, httplib::Response& res) {
      if (!res.body.empty()) return httplib::Server::HandlerResponse::Unhandled;
      std::string code = "http_" + std::to_string(res.status), msg = "HTTP status " + std::to_string(res.status);
      if (res.status == 404) code = "not_found", msg = "no route " + req.method + " " + req.path;
      if (res.status == 413)
        code = "payload_too_large",
        msg = "request body exceeds the limit of " + std::to_string(std::max(opt.max_upload_bytes, opt.max_json_bytes)) + " bytes";
      if (res.status == 400) code = "bad_request";
      SendError(res, res.status, code, msg, "");
      return httplib::Server::HandlerResponse::Handled;
    }));

    http.Get("/api/health", [this](const httplib::Request&, httplib::Response& res) {
      Guard(res, [&] {
        json h = service.Health();
        h["limits"] = Limits();
        h["streams"] = streams.load();
        SendJson(res, h.dump());
      });
    });
    http.Get("/api/parameters", [this](const httplib::Request&, httplib::Response& res) {
      Guard(res, [&] {
        json p = service.Parameters();
        p["limits"] = Limits();
        SendJson(res, p.dump());
      });
    });
    http.Get("/api/trials", [this](const httplib::Request&, httplib::Response& res) {
      Guard(res, [&] { SendJson(res, service.TrialsJsonText()); });
    });
    http.Get(R"(/api/trials/([^/]+))", [this](const httplib::Request& req, httplib::Response& res) {
      Guard(res, [&] { SendJson(res, service.TrialJson(req.matches[1]).dump()); });
    });
    if (jobs) {
      JobRoutes();
      StudyRoutes();
    }
    http.Post("/api/simulate", [this](const httplib::Request& req, httplib::Response& res) {
      Guard(res, [&] { SendJson(res, service.Simulate(ParseJsonBody(req, opt.max_json_bytes))->response_json); });
    });
    http.Post("/api/sweep", [this](const httplib::Request& req, httplib::Response& res) {
      Guard(res, [&] { SendJson(res, service.Sweep(ParseJsonBody(req, opt.max_json_bytes)).dump()); });
    });
    http.Post("/api/datasets", [this](const httplib::Request& req, httplib::Response& res) {
      Guard(res, [&] {
        if (req.body.size() > opt.max_upload_bytes)
          throw ApiError(413, "payload_too_large", "file",
                         "upload of " + std::to_string(req.body.size()) + " bytes exceeds the limit of " +
                             std::to_string(opt.max_upload_bytes) + " bytes");
        std::string name, content;
        if (req.is_multipart_form_data()) {
          if (!req.has_file("file"))
            throw ApiError(400, "missing_field", "file", "multipart upload without a 'file' field");
          const auto f = req.get_file_value("file");
          name = f.filename;
          content = f.content;
        } else {
          if (!req.has_param("filename"))
            throw ApiError(400, "missing_field", "filename",
                           "send the recording as multipart field 'file', or as the body with ?filename=NAME.ext");
          name = req.get_param_value("filename");
          content = req.body;
        }
        SendJson(res, json{{"trial", service.AddDataset(name, content)}}.dump(), 201);
      });
    });
    http.Get(R"(/api/runs/([^/]+))", [this](const httplib::Request& req, httplib::Response& res) {
      Guard(res, [&] { SendJson(res, service.FindRun(req.matches[1])->response_json); });
    });
    http.Get(R"(/api/runs/([^/]+)/series\.csv)", [this](const httplib::Request& req, httplib::Response& res) {
      Guard(res, [&] {
        auto run = service.FindRun(req.matches[1]);
        res.set_header("Content-Disposition", "attachment; filename=\"" + run->id + ".csv\"");
        res.set_content(Service::SeriesCsv(*run), "text/csv");
      });
    });
    auto frame = [this](const httplib::Request& req, httplib::Response& res, bool png) {
      Guard(res, [&] {
        auto run = service.FindRun(req.matches[1]);
        const RunFrames& f = run->frames;
        if (f.t_s.empty()) throw ApiError(404, "not_found", "t", "the run has no frames");
        const double t = QueryNumber(req, "t", f.t_begin_s(), f.t_begin_s(), f.t_end_s(), "s");
        const FrameSize size = QuerySize(req);
        const int quality = static_cast<int>(QueryNumber(req, "quality", 85, 10, 100, ""));
        auto lease = renderers.Take();
        const Image& img = lease->renderer.Render(SceneAt(f, t), size.width, size.height);
        res.set_header("Cache-Control", "no-store");
        if (png)
          res.set_content(EncodePng(img), "image/png");
        else
          res.set_content(lease->jpeg.Encode(img, quality), "image/jpeg");
      });
    };
    http.Get(R"(/api/runs/([^/]+)/frame\.png)", [frame](const httplib::Request& q, httplib::Response& r) { frame(q, r, true); });
    http.Get(R"(/api/runs/([^/]+)/frame\.jpg)", [frame](const httplib::Request& q, httplib::Response& r) { frame(q, r, false); });
    http.Get(R"(/api/runs/([^/]+)/stream\.mjpeg)", [this](const httplib::Request& req, httplib::Response& res) {
      Guard(res, [&] { Stream(req, res); });
    });

    if (opt.test_routes)
      http.Get("/api/_test/throw", [](const httplib::Request& req, httplib::Response&) {
        if (req.get_param_value("kind") == "other") throw 42;  // not a std::exception
        throw std::runtime_error("deliberate failure of a test route");
      });

    // Static files of the UI folder, from memory.
    http.Get(R"(/(.*))", [this](const httplib::Request& req, httplib::Response& res) {
      std::string path = req.path == "/" ? "/index.html" : req.path;
      auto it = files.find(path);
      if (it == files.end()) {
        SendError(res, 404, "not_found", "no such file: " + req.path, "");
        return;
      }
      res.set_header("Cache-Control", "no-cache");
      res.set_content(it->second.content, it->second.mime);
    });
  }

  // multipart/x-mixed-replace JPEG frames of the swing, looping (with a short hold at the end).
  void Stream(const httplib::Request& req, httplib::Response& res) {
    auto run = service.FindRun(req.matches[1]);
    if (run->frames.t_s.empty()) throw ApiError(404, "not_found", "run_id", "the run has no frames");
    struct State {
      Impl* impl;
      std::shared_ptr<const Run> run;
      double fps, speed, t0;
      FrameSize size;
      int quality;
      long max_frames;
      long frame = 0;
      std::chrono::steady_clock::time_point next;
      std::unique_ptr<RendererPool::Lease> lease;
      ~State() { --impl->streams; }
    };
    const RunFrames& f = run->frames;
    const double fps = QueryNumber(req, "fps", 30, 1, 60, "frames/s");
    const double speed = QueryNumber(req, "speed", 1, 0.05, 4, "x real time");
    const double t0 = QueryNumber(req, "t0", f.t_begin_s(), f.t_begin_s(), f.t_end_s(), "s");
    const FrameSize size = QuerySize(req);
    const int quality = static_cast<int>(QueryNumber(req, "quality", 80, 10, 100, ""));
    const long max_frames = static_cast<long>(QueryNumber(req, "max_frames", 0, 0, 1e6, "frames"));
    const int open = ++streams;  // ~State gives the slot back
    auto st = std::make_shared<State>();
    st->impl = this;
    if (open > opt.max_streams)
      throw ApiError(503, "too_many_streams", "", "at most " + std::to_string(opt.max_streams) + " streams at once");
    st->run = run;
    st->fps = fps;
    st->speed = speed;
    st->t0 = t0;
    st->size = size;
    st->quality = quality;
    st->max_frames = max_frames;
    st->next = std::chrono::steady_clock::now();
    res.set_header("Cache-Control", "no-cache, no-store");
    res.set_chunked_content_provider(
        "multipart/x-mixed-replace; boundary=kneesimframe", [st](size_t, httplib::DataSink& sink) {
          Impl* self = st->impl;
          {
            std::unique_lock<std::mutex> lock(self->stop_mu);
            self->stop_cv.wait_until(lock, st->next, [self] { return self->stopping.load(); });
          }
          if (self->stopping) {
            sink.done();
            return true;
          }
          if (!st->lease) st->lease = std::make_unique<RendererPool::Lease>(self->renderers.Take());
          const RunFrames& fr = st->run->frames;
          const double hold_s = 0.4;  // still frame at heel contact before looping
          const double span = fr.t_end_s() - fr.t_begin_s();
          const double cycle = span + hold_s;
          double u = std::fmod(st->t0 - fr.t_begin_s() + st->frame * st->speed / st->fps, cycle);
          const double t = fr.t_begin_s() + std::min(u, span);
          const Image& img = (*st->lease)->renderer.Render(SceneAt(fr, t), st->size.width, st->size.height);
          const std::string jpg = (*st->lease)->jpeg.Encode(img, st->quality);
          const std::string head = "--kneesimframe\r\nContent-Type: image/jpeg\r\nContent-Length: " + std::to_string(jpg.size()) +
                                   "\r\nX-Frame-Time-s: " + FormatNumber(t) + "\r\n\r\n";
          std::string part;
          part.reserve(head.size() + jpg.size() + 2);
          part.append(head).append(jpg).append("\r\n");
          if (!sink.write(part.data(), part.size())) return false;
          if (self->access_log) self->access_log->AddStreamed(part.size());
          ++st->frame;
          st->next += std::chrono::microseconds(static_cast<long>(1e6 / st->fps));
          const auto now = std::chrono::steady_clock::now();
          if (st->next < now - std::chrono::milliseconds(200)) st->next = now;  // fell behind: do not burst
          if (st->max_frames > 0 && st->frame >= st->max_frames) sink.done();
          return true;
        });
  }
};

Server::Server(ServerOptions opt) : impl_(std::make_unique<Impl>(std::move(opt))) {}

JobManager* Server::jobs() { return impl_->jobs.get(); }

Server::~Server() {
  if (impl_) Stop();
}

int Server::Bind() {
  const auto& o = impl_->opt;
  if (o.port < 0 || o.port > 65535) throw InputError("port", std::to_string(o.port) + " is not a port (allowed 0..65535)");
  if (o.port == 0) {
    impl_->port = impl_->http.bind_to_any_port(o.host);
    if (impl_->port <= 0) throw InputError("host", "cannot bind " + o.host + " to any port");
  } else {
    if (!impl_->http.bind_to_port(o.host, o.port))
      throw InputError("port", "cannot bind " + o.host + ":" + std::to_string(o.port) + " (in use, or not an address of this machine)");
    impl_->port = o.port;
  }
  return impl_->port;
}

bool Server::Listen() {
  if (impl_->stopping) return true;  // stopped before it ran
  return impl_->http.listen_after_bind();
}

void Server::Stop() {
  {
    std::lock_guard<std::mutex> lock(impl_->stop_mu);
    impl_->stopping = true;
  }
  impl_->stop_cv.notify_all();
  impl_->http.stop();
}

bool Server::IsRunning() const { return impl_->http.is_running(); }
int Server::port() const { return impl_->port; }
std::string Server::Url() const {
  const std::string& h = impl_->opt.host;
  const std::string host = h.find(':') != std::string::npos ? "[" + h + "]" : (h == "0.0.0.0" ? "127.0.0.1" : h);
  return "http://" + host + ":" + std::to_string(impl_->port) + "/";
}
Service& Server::service() { return impl_->service; }
const ServerOptions& Server::options() const { return impl_->opt; }

}  // namespace kneesim::web
