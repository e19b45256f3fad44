# m23_image: decoding captured frames into linear 16-bit images with their exposure metadata
# (RAW through LibRaw, 8/16-bit through OpenCV, EXIF through libexif; PNG and TIFF also by rows
# through libpng and libtiff). Below drivers, capture and pipeline, which all read frames.
find_package(PkgConfig REQUIRED)
pkg_check_modules(LIBRAW REQUIRED IMPORTED_TARGET libraw)
pkg_check_modules(LIBEXIF REQUIRED IMPORTED_TARGET libexif)
# PNG and TIFF by rows (row_decode.h): the libraries OpenCV's own readers use, called directly
# because OpenCV decodes only whole images.
find_package(PNG REQUIRED)
find_package(TIFF REQUIRED)
m23_add_library(NAME image
  SRCS
    decode.cc
    row_decode.cc
    internal/linearize.cc
  PUBLIC_LINK_LIBS
    m23::core
  PRIVATE_LINK_LIBS
    PkgConfig::LIBRAW
    PkgConfig::LIBEXIF
    PNG::PNG
    TIFF::TIFF
    opencv_imgproc
    opencv_imgcodecs
)
