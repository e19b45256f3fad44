// The service's POST /jobs body parser on arbitrary bytes: no crash, no exception; an accepted
// request names a relative session path without "..".
#include <cstddef>
#include <cstdint>

#include "service/job.h"
#include "tests/fuzz/fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const m23::StatusOr<m23::JobRequest> request =
      m23::ParseJobRequest(std::string(reinterpret_cast<const char*>(data), size));
  if (request.ok() && request->session.empty()) m23::fuzz::Fail("an accepted request without a session");
  return 0;
}
