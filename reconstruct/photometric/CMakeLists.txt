# Photometric stereo (m23_photometric): light files, radiometry, L2 and robust solvers streamed in
# bands of rows, the `merge23d ps` command and its benchmark. Image decoding is injected by the
# caller (ImageDecoder for whole frames, RowReaderOpener for frames by rows, core/row_image.h)
# because reconstruct depends on core only.
m23_add_library(NAME photometric
  SRCS
    photometric_stereo.cc
    internal/ps_block.cc
  PUBLIC_LINK_LIBS
    m23::core
    m23::lights
  PRIVATE_LINK_LIBS
    opencv_imgcodecs
)
# The block solver's loops are what the solver's speed is: -O3 lets GCC vectorise them fully, and
# -fno-math-errno lets a square root of 8 lanes be one instruction (nothing there reads errno).
set_source_files_properties(internal/ps_block.cc PROPERTIES COMPILE_OPTIONS "-O3;-fno-math-errno")
