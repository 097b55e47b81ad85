# CMake toolchain file: the controller library (not the example) for {{ cpu }} with
# arm-none-eabi-gcc (Debian: gcc-arm-none-eabi libnewlib-arm-none-eabi):
#   cmake -S . -B build-{{ cpu }}-cmake -DCMAKE_TOOLCHAIN_FILE=toolchain-{{ cpu }}.cmake
#   cmake --build build-{{ cpu }}-cmake
set(CMAKE_SYSTEM_NAME Generic)
set(CMAKE_SYSTEM_PROCESSOR arm)
set(CMAKE_C_COMPILER arm-none-eabi-gcc)
set(CMAKE_TRY_COMPILE_TARGET_TYPE STATIC_LIBRARY)
set(CMAKE_C_FLAGS_INIT "{{ flags }}")
