// A real Isochron server for the tests: `python -m service.server` started as a child process
// on a free port (--port 0; the port is read from its "isochron listening on port N" line),
// stopped with SIGTERM when the object goes.
#pragma once

#include <sys/types.h>

#include <string>
#include <vector>

namespace isochron_test {

// The repository root (compiled in) and the interpreter: $ISOCHRON_PYTHON, else the
// repository's .venv/bin/python.
std::string RepoRoot();
std::string Python();

class ServerProcess {
 public:
  explicit ServerProcess(const std::vector<std::string>& extra_args = {});
  ~ServerProcess();
  ServerProcess(const ServerProcess&) = delete;
  ServerProcess& operator=(const ServerProcess&) = delete;

  int port() const { return port_; }
  std::string address() const { return "127.0.0.1:" + std::to_string(port_); }

 private:
  pid_t pid_ = -1;
  int stdout_fd_ = -1;  // kept open: a closed pipe would kill the server on its next print
  int port_ = 0;
  std::string log_path_;
};

// One server shared by every test of the program, started on first use.
const ServerProcess& SharedServer();

// Runs a command line with /bin/sh, returns its exit code and its stdout (+ stderr).
int RunCommand(const std::string& command, std::string* output);

}  // namespace isochron_test
