/* QEMU's mps2-an386 (Cortex-M4F): 4 MiB SSRAM1 at 0 for code and the embedded fixtures,
   4 MiB SSRAM2/3 at 0x2000_0000 for data, the static agent and the stack. */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 4M
  RAM   : ORIGIN = 0x20000000, LENGTH = 4M
}
