# Decoding of frames: RAW through LibRaw (DNGs written by the virtual rig's writer), 8/16-bit, EXIF.
find_package(OpenCV 4 REQUIRED COMPONENTS core imgcodecs)
m23_add_test(NAME image/decode SRCS decode_test.cc
  LINK_LIBS m23::image m23::virtual_rig m23::testing_exif opencv_imgcodecs TIMEOUT 60)

find_package(PNG REQUIRED)
find_package(TIFF REQUIRED)
m23_add_test(NAME image/row_decode SRCS row_decode_test.cc LINK_LIBS m23::image PNG::PNG TIFF::TIFF opencv_imgcodecs TIMEOUT 60)
