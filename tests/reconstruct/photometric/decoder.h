// The glue every photometric test uses to decode files: drivers/camera's DecodeImage behind the
// library's ImageDecoder (the library itself depends on core only).
#pragma once

#include "image/decode.h"
#include "reconstruct/photometric/photometric_stereo.h"

namespace m23::testing {

inline ImageDecoder CameraDecoder(const DecodeOptions& options = {}) {
  return [options](const std::filesystem::path& path) -> StatusOr<LinearImage> {
    M23_ASSIGN_OR_RETURN(DecodedImage decoded, DecodeImage(path, options));
    return LinearImage{decoded.image, decoded.metadata.saturation_level};
  };
}

}  // namespace m23::testing
