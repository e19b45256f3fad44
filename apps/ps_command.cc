// merge23d ps: photometric stereo of one view from an image list and a light file.
#include <iostream>

#include "apps/command.h"
#include "image/decode.h"
#include "image/row_decode.h"
#include "pipeline/ps_files.h"

namespace m23::apps {
namespace {

struct PsArgs {
  PsCommandArgs command;
  double gamma = 0;  // 0: the sRGB curve for 8-bit files
};

}  // namespace

void RegisterPs(CLI::App& app, Runner* run) {
  auto args = std::make_shared<PsArgs>();
  CLI::App* cmd = app.add_subcommand("ps", "Photometric stereo: normals, albedo, mask and confidence of one view");
  cmd->add_option("--images", args->command.images, "image list file, or a glob such as 'dir/*.tga'")->required();
  cmd->add_option("--lights", args->command.lights,
                  "lights: lights.json, RTI .lp, a count-then-vectors .txt, or DiLiGenT light_directions.txt")
      ->required();
  cmd->add_option("--mask", args->command.mask, "object mask image (default: the list's mask, else none)");
  cmd->add_option("--ambient", args->command.ambient, "ambient frame (all lights off) to subtract");
  cmd->add_option("--method", args->command.options.method, "l2 or robust")->capture_default_str();
  cmd->add_option("--gamma", args->gamma,
                  "8-bit inputs: decode with v^gamma instead of the inverse sRGB curve (1 = linear)");
  cmd->add_option("--truth", args->command.truth, "true normal map (normals.exr) to report angular errors against");
  cmd->add_option("--out", args->command.out, "output directory")->required();
  cmd->add_flag("--json", args->command.json, "print a JSON summary");
  cmd->callback([run, args] {
    *run = [args]() -> Status {
      DecodeOptions decode;
      decode.gamma_8bit = args->gamma;
      M23_RETURN_IF_ERROR(decode.Check().WithContext("--gamma"));
      PsCommandArgs command = args->command;
      command.decode = [decode](const std::filesystem::path& path) -> StatusOr<LinearImage> {
        M23_ASSIGN_OR_RETURN(DecodedImage decoded, DecodeImage(path, decode));
        return LinearImage{decoded.image, decoded.metadata.saturation_level};
      };
      command.open_rows = RowDecoderOpener(decode);
      return RunPsCommand(command, std::cout);
    };
  });
}

}  // namespace m23::apps
