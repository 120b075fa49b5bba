#include "subprocess.hpp"

#include <fcntl.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <fstream>
#include <sstream>

#include "orthosim/core/error.hpp"

extern char** environ;

namespace orthosim::cli {
namespace {
std::string read_and_remove(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  std::remove(path.c_str());
  return s.str();
}
}  // namespace

ChildResult run_self(const std::vector<std::string>& args, const std::filesystem::path& cwd) {
  char out_name[] = "/tmp/orthosim-child-out-XXXXXX";
  char err_name[] = "/tmp/orthosim-child-err-XXXXXX";
  const int out_fd = ::mkstemp(out_name);
  const int err_fd = ::mkstemp(err_name);
  if (out_fd < 0 || err_fd < 0) throw ComputationError("cannot create temporary files for a child process");
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_adddup2(&actions, out_fd, STDOUT_FILENO);
  posix_spawn_file_actions_adddup2(&actions, err_fd, STDERR_FILENO);
  posix_spawn_file_actions_addopen(&actions, STDIN_FILENO, "/dev/null", O_RDONLY, 0);
  const std::string cwd_text = cwd.string();
  if (!cwd_text.empty()) posix_spawn_file_actions_addchdir_np(&actions, cwd_text.c_str());
  std::vector<std::string> argv_storage;
  argv_storage.push_back("orthosim");
  argv_storage.insert(argv_storage.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (auto& a : argv_storage) argv.push_back(a.data());
  argv.push_back(nullptr);
  pid_t pid = 0;
  // The executable is resolved before the child changes directory.
  static const std::string self = std::filesystem::read_symlink("/proc/self/exe").string();
  const int rc = posix_spawn(&pid, self.c_str(), &actions, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  ::close(out_fd);
  ::close(err_fd);
  ChildResult result;
  if (rc == 0) {
    int status = 0;
    while (::waitpid(pid, &status, 0) < 0) {
    }
    result.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  }
  result.out = read_and_remove(out_name);
  result.err = read_and_remove(err_name);
  if (rc != 0) throw ComputationError("cannot start a child orthosim process");
  return result;
}

}  // namespace orthosim::cli
