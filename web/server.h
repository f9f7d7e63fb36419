// The embedded HTTP server of `kneesim serve` (cpp-httplib): the REST API of web/service.h, rendered
// frames and the MJPEG stream, and the browser UI's static files. httplib stays inside server.cpp
// (its <resolv.h> breaks Eigen included after it).
//
// Routes (JSON unless stated; errors {"error": {"code", "message", "field"}} with 4xx/5xx):
//   GET  /api/health, /api/parameters, /api/trials, /api/trials/{id}
//   POST /api/simulate, /api/sweep, /api/datasets (multipart field "file", or a raw body with ?filename=;
//        the event options, "calibrate_events", as further fields or query parameters: Service::AddDataset)
//   GET  /api/runs/{id}, /api/runs/{id}/series.csv, /api/runs/{id}/frame.png?t=&width=&height=,
//        /api/runs/{id}/frame.jpg?..., /api/runs/{id}/stream.mjpeg?fps=&speed=&t0=&width=&height=&max_frames=
//   POST /api/jobs (batch spec, 202), GET /api/jobs, GET /api/jobs/{id}, /api/jobs/{id}/results.csv|.json,
//   DELETE /api/jobs/{id}: batch jobs stored in SQLite (web/jobs.h), when db_path is set
//   POST /api/studies, GET /api/studies, /api/studies/{id}?rows=1, /api/studies/{id}/results.csv,
//   DELETE /api/studies/{id}: what-if studies on the same queue, when db_path is set
//   GET/POST /api/scenarios: named parameter sets kept in the database (web/user_store.h), when db_path
//   is set; uploads are kept there too and processed again at the next start
//   GET  / and /{file}: the UI folder only (loaded at start; nothing outside it is reachable)
//
// Every request's head is checked before its body is read (Host, token, Origin, Content-Type,
// Content-Length against the route's limit); refused requests run nothing. Connections are
// served by web/connections.h (slow and idle clients hold no thread).
#pragma once

#include <cstddef>
#include <memory>
#include <string>
#include <vector>

#include "web/jobs/jobs.h"
#include "web/service.h"

namespace kneesim::web {

struct ServerOptions {
  std::string host = "127.0.0.1";         // loopback unless asked otherwise
  int port = 8080;                        // 0: any free port (see Server::port after Bind)
  std::string ui_dir;                     // served at /; empty: DefaultUiDir()
  size_t max_json_bytes = 1 << 20;        // body limit of JSON requests (413 above, before reading it)
  size_t max_upload_bytes = 64 << 20;     // body limit of POST /api/datasets (413 above, before reading it)
  int threads = 0;                        // request threads; 0: max(4, 2 x cores) (web/README.md, "Connections")
  int max_streams = 4;                    // concurrent MJPEG streams (503 above), on threads of their own
  int max_uploads_in_flight = 2;          // concurrent uploads (503 above)
  double header_timeout_s = 5;            // first byte of a request to the end of its head (408 after)
  double keep_alive_timeout_s = 5;        // an idle connection is closed after this
  int max_requests_per_connection = 100;  // then the connection is closed ("Connection: close")
  int max_connections = 256;              // open at once (the longest idle is closed to make room)
  // Host names the server answers to besides the address it is bound to (and, bound to a loopback
  // address, 127.0.0.1, localhost and [::1]): "name" (on the server's port) or "name:port".
  std::vector<std::string> allow_hosts;
  // When set, every request needs it ("Authorization: Bearer TOKEN", or the cookie the UI gets by
  // opening /?token=TOKEN once); required when host is not a loopback address. 16+ characters of
  // A-Z a-z 0-9 . _ ~ + / = -.
  std::string token;
  bool test_routes = false;  // adds GET /api/_test/throw?kind=std|other (tests of the 500 path)
  std::string db_path;       // SQLite file of the batch jobs; empty: no /api/jobs routes
  int job_workers = 0;       // threads that run batch jobs (0: one per core)
  // One line per request: time (ISO 8601 UTC), remote address, method, target (cut at 200
  // characters), status, body bytes, duration in ms. "": no log, "-": stderr, else a file
  // appended to (InputError when it cannot be opened).
  std::string access_log;
  ServiceOptions service;
};

// The UI folder the build prepared (assets/web plus the npm packages' files).
std::string DefaultUiDir();

class Server {
 public:
  // Takes the job database's lock and opens it, then loads the UI folder and the trials; throws
  // InputError when any is unusable (a database another server holds names that server's pid).
  explicit Server(ServerOptions opt);
  ~Server();  // stops and joins if still running
  Server(const Server&) = delete;
  Server& operator=(const Server&) = delete;

  // Binds host:port (port 0: any free port) and returns the port. Throws InputError on failure.
  int Bind();
  // Serves until Stop(); call after Bind() (blocks). Returns false when listening failed.
  bool Listen();
  // Stops serving, ends open streams; safe from any thread, idempotent.
  void Stop();
  bool IsRunning() const;
  int port() const;
  std::string Url() const;  // http://host:port/
  Service& service();
  JobManager* jobs();  // nullptr without a job database
  const ServerOptions& options() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace kneesim::web
