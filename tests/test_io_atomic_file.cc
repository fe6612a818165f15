// util::write_file_atomic, the one writer of every output file: whole files or none, unique
// temporaries, and targets that are not regular files written through or refused, never replaced.
#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <catch2/catch.hpp>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <thread>
#include <vector>

#include "mopt/error.h"
#include "util/atomic_file.h"

namespace fs = std::filesystem;
using mopt::util::write_file_atomic;

namespace {

fs::path fresh_dir(const std::string& name) {
  const fs::path d = fs::path(MOPT_BINARY_DIR) / "test_io_atomic_file" / name;
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

int entries(const fs::path& d) {
  int n = 0;
  for (const auto& e : fs::directory_iterator(d)) {
    (void)e;
    ++n;
  }
  return n;
}

}  // namespace

TEST_CASE("a regular file is replaced whole, keeps its permissions, and no temporary is left") {
  const fs::path d = fresh_dir("regular");
  const fs::path f = d / "out.json";
  write_file_atomic(f.string(), std::string("first"));
  CHECK(slurp(f) == "first");
  ::chmod(f.c_str(), 0640);
  write_file_atomic(f.string(), std::string("second, longer"));
  CHECK(slurp(f) == "second, longer");
  struct stat st {};
  REQUIRE(::stat(f.c_str(), &st) == 0);
  CHECK((st.st_mode & 0777) == 0640);
  CHECK(entries(d) == 1);
  // A relative name (no folder part) works too.
  const fs::path old = fs::current_path();
  fs::current_path(d);
  write_file_atomic("rel.txt", std::string("r"));
  fs::current_path(old);
  CHECK(slurp(d / "rel.txt") == "r");
}

TEST_CASE("concurrent writers of one path use distinct temporaries; the result is one whole file") {
  const fs::path d = fresh_dir("concurrent");
  const fs::path f = d / "same.txt";
  std::vector<std::thread> threads;
  for (int t = 0; t < 8; ++t)
    threads.emplace_back([&, t] {
      const std::string text(10000 + t, static_cast<char>('a' + t));
      for (int k = 0; k < 20; ++k) write_file_atomic(f.string(), text);
    });
  for (auto& th : threads) th.join();
  const std::string got = slurp(f);
  REQUIRE(got.size() >= 10000);
  CHECK(got == std::string(got.size(), got[0]));
  CHECK(got.size() == 10000u + static_cast<size_t>(got[0] - 'a'));
  CHECK(entries(d) == 1);
}

TEST_CASE("a symlink is followed: its target is replaced, the link stays a link") {
  const fs::path d = fresh_dir("symlink");
  const fs::path target = d / "real.json", link = d / "link.json";
  write_file_atomic(target.string(), std::string("old"));
  fs::create_symlink("real.json", link);  // relative, as `ln -s` makes them
  write_file_atomic(link.string(), std::string("new"));
  CHECK(fs::is_symlink(link));
  CHECK(slurp(target) == "new");
  CHECK(entries(d) == 2);
  // A dangling link is refused, and left as it is.
  const fs::path dangling = d / "dangling.json";
  fs::create_symlink("nowhere/missing.json", dangling);
  CHECK_THROWS_WITH(write_file_atomic(dangling.string(), std::string("x")),
                    Catch::Contains("dangling.json") && Catch::Contains("symlink"));
  CHECK(fs::is_symlink(dangling));
}

TEST_CASE("character devices are written through, never replaced: /dev/null, /dev/full") {
  write_file_atomic("/dev/null", std::string("discarded"));
  struct stat st {};
  REQUIRE(::stat("/dev/null", &st) == 0);
  CHECK(S_ISCHR(st.st_mode));
  // /dev/full: the write fails with ENOSPC, reported; the device is untouched.
  if (::access("/dev/full", W_OK) == 0) {
    CHECK_THROWS_WITH(write_file_atomic("/dev/full", std::string(100, 'x')),
                      Catch::Contains("/dev/full") && Catch::Contains("No space left"));
    REQUIRE(::stat("/dev/full", &st) == 0);
    CHECK(S_ISCHR(st.st_mode));
  }
}

TEST_CASE("a FIFO is written through when it has a reader, an error (not a hang) without one") {
  const fs::path d = fresh_dir("fifo");
  const fs::path p = d / "pipe";
  REQUIRE(::mkfifo(p.c_str(), 0600) == 0);
  CHECK_THROWS_WITH(write_file_atomic(p.string(), std::string("x")),
                    Catch::Contains("pipe") && Catch::Contains("FIFO without a reader"));
  std::string got;
  std::thread reader([&] {
    const int fd = ::open(p.c_str(), O_RDONLY);
    char buf[256];
    ssize_t n;
    while ((n = ::read(fd, buf, sizeof buf)) > 0) got.append(buf, static_cast<size_t>(n));
    ::close(fd);
  });
  // The reader may not have opened yet: retry for up to a few seconds.
  bool written = false;
  for (int i = 0; i < 500 && !written; ++i) {
    try {
      write_file_atomic(p.string(), std::string("through the pipe"));
      written = true;
    } catch (const mopt::Error&) {
      ::usleep(10000);
    }
  }
  if (!written) ::close(::open(p.c_str(), O_WRONLY));  // release the reader
  reader.join();
  CHECK(written);
  CHECK(got == "through the pipe");
  struct stat st {};
  REQUIRE(::lstat(p.c_str(), &st) == 0);
  CHECK(S_ISFIFO(st.st_mode));
}

TEST_CASE("a directory is refused; a missing folder is an error naming the path") {
  const fs::path d = fresh_dir("dir");
  fs::create_directories(d / "sub");
  CHECK_THROWS_WITH(write_file_atomic((d / "sub").string(), std::string("x")),
                    Catch::Contains("directory") && Catch::Contains("refusing"));
  CHECK(fs::is_directory(d / "sub"));
  CHECK_THROWS_WITH(write_file_atomic((d / "no" / "such" / "f.txt").string(), std::string("x")),
                    Catch::Contains("f.txt"));
}
