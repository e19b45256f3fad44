#include "apps/command.h"

#include <cstdio>

namespace m23::apps {

int ExitCodeFor(const Status& status) {
  switch (status.code()) {
    case StatusCode::kOk: return 0;
    case StatusCode::kInvalidInput:
    case StatusCode::kNotFound: return 2;
    default: return 1;
  }
}

void PrintJson(const std::string& json_text) {
  std::fputs(json_text.c_str(), stdout);
  std::fputc('\n', stdout);
  std::fflush(stdout);
}

}  // namespace m23::apps
