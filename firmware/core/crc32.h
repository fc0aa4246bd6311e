/* CRC-32/ISO-HDLC (zlib's crc32; check value 0xCBF43926 for "123456789"), table-driven:
 * about 10 cycles a byte on a Cortex-M4 (the F4's CRC unit computes another CRC, MPEG-2). */
#ifndef CRC32_H
#define CRC32_H

#include <stddef.h>
#include <stdint.h>

/* crc32_update(crc32_update(CRC32_INIT, a), b) ^ CRC32_FINAL is the CRC of a then b */
#define CRC32_INIT 0xFFFFFFFFu
#define CRC32_FINAL 0xFFFFFFFFu
uint32_t crc32_update(uint32_t state, const uint8_t *data, size_t n);
uint32_t crc32(const uint8_t *data, size_t n);

#endif
