/* version.h -- firmware version reported by HELLO (semantic versioning). */
#ifndef M23_FIRMWARE_VERSION_H_
#define M23_FIRMWARE_VERSION_H_

#define FW_VERSION_MAJOR 1
#define FW_VERSION_MINOR 1
#define FW_VERSION_PATCH 0

#endif /* M23_FIRMWARE_VERSION_H_ */
