# m23_image: decoding captured frames into linear 16-bit images with their exposure metadata
# (RAW through LibRaw, 8/16-bit through OpenCV, EXIF through libexif). Below drivers, capture and
# pipeline, which all read frames.
find_package(PkgConfig REQUIRED)
pkg_check_modules(LIBRAW REQUIRED IMPORTED_TARGET libraw)
pkg_check_modules(LIBEXIF REQUIRED IMPORTED_TARGET libexif)
m23_add_library(NAME image
  SRCS
    decode.cc
  PUBLIC_LINK_LIBS
    m23::core
  PRIVATE_LINK_LIBS
    PkgConfig::LIBRAW
    PkgConfig::LIBEXIF
    opencv_imgproc
    opencv_imgcodecs
)
