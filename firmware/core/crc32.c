#include "crc32.h"

#include "crc32_table.h"

uint32_t crc32_update(uint32_t state, const uint8_t *data, size_t n)
{
    while (n--)
        state = crc32_table[(state ^ *data++) & 0xFFu] ^ (state >> 8);
    return state;
}

uint32_t crc32(const uint8_t *data, size_t n)
{
    return crc32_update(CRC32_INIT, data, n) ^ CRC32_FINAL;
}
