"""Teensy 4.0 firmware images: read an Intel HEX and an ELF, check the target, report the memory use.

What ``scripts/build-firmware.sh`` prints after a build (``report``) and runs for ``--check FILE.hex``
(``check``). Standard library only (it runs before the project's virtualenv exists).

A Teensy 4.0 image (the Teensy 4 core's ``imxrt1062.ld`` and ``bootdata.c``) lies wholly in the
i.MX RT1062's FlexSPI flash window, 0x60000000 + 1984 KiB (the last 64 KiB of the 2 MiB chip hold
the EEPROM emulation and the recovery image), and starts with

- at 0x60000000 the FlexSPI NOR configuration block: tag ``FCFB`` (0x42464346), and at offset 0x50
  the serial flash size, 2 MiB on a Teensy 4.0 (8 MiB on a 4.1, 16 MiB on a MicroMod);
- at 0x60001000 the image vector table (IVT): header 0x432000D1 (tag 0xD1, length 32, version
  0x43), the entry point (``ResetHandler``, in flash), its own address, and the address of the boot
  data ``{0x60000000, image length, 0}``.

    python -m rfpt_tools.fw_image check FILE.hex
    python -m rfpt_tools.fw_image report FILE.elf FILE.hex [--stack-usage DIR] [--map FILE.map --parts A.a,...]
"""
from __future__ import annotations

import argparse
import pathlib
import struct
import sys
from dataclasses import dataclass, field
from typing import Dict, List, Optional, Sequence, Tuple

__all__ = ['FLASH_START', 'FLASH_SIZE', 'IVT_ADDR', 'IhexError', 'read_ihex', 'TeensyImage',
           'check_teensy40', 'elf_sections', 'elf_symbols', 'memory_use', 'worst_stack_frames',
           'archive_use', 'main']

PROG = 'build-firmware'
FLASH_START = 0x6000_0000
#: Program flash of a Teensy 4.0 (``imxrt1062.ld``: FLASH LENGTH = 1984K).
FLASH_SIZE = 1984 * 1024
IVT_ADDR = FLASH_START + 0x1000
IVT_HEADER = 0x432000D1
FCFB_TAG = 0x42464346
#: FlexSPI serial flash size (configuration block offset 0x50) -> board.
FLASH_CHIPS = {0x0020_0000: 'Teensy 4.0', 0x0080_0000: 'Teensy 4.1', 0x0100_0000: 'Teensy MicroMod'}
ITCM = (0x0000_0000, 512 * 1024)
DTCM = (0x2000_0000, 512 * 1024)
OCRAM = (0x2020_0000, 512 * 1024)
#: FlexRAM (ITCM + DTCM) is given out in 32 KiB banks.
FLEXRAM_BANK = 32 * 1024


class IhexError(ValueError):
    """The file is not valid Intel HEX (the message names the line)."""


def _ihex_record(lineno: int, line: str) -> Tuple[int, int, bytes]:
    if not line.startswith(':'):
        raise IhexError(f'line {lineno}: no start code ":"')
    try:
        raw = bytes.fromhex(line[1:])
    except ValueError:
        raise IhexError(f'line {lineno}: not hexadecimal') from None
    if len(raw) < 5 or len(raw) != 5 + raw[0]:
        raise IhexError(f'line {lineno}: length field {raw[0] if raw else 0} does not match the record')
    if sum(raw) & 0xFF:
        raise IhexError(f'line {lineno}: checksum mismatch')
    return raw[3], (raw[1] << 8) | raw[2], raw[4:-1]


def read_ihex(text: str) -> Dict[int, int]:
    """Parse Intel HEX into a map address -> byte.

    Record types 00 (data), 01 (end of file), 02/04 (extended segment / linear address), 03/05
    (start address, ignored: the IVT gives the entry).

    Parameters
    ----------
    text : str
        The file's contents.

    Returns
    -------
    dict
        Absolute address -> byte value.

    Raises
    ------
    IhexError
        On a malformed record, a checksum error, overlapping data, or no end-of-file record.
    """
    data: Dict[int, int] = {}
    base = 0
    for lineno, line in enumerate(text.splitlines(), 1):
        line = line.strip()
        if not line:
            continue
        rtype, offset, payload = _ihex_record(lineno, line)
        if rtype == 0x00:
            for i, b in enumerate(payload):
                addr = base + offset + i
                if addr in data:
                    raise IhexError(f'line {lineno}: address 0x{addr:08x} written twice')
                data[addr] = b
        elif rtype == 0x01:
            return data
        elif rtype in (0x02, 0x04):
            if len(payload) != 2:
                raise IhexError(f'line {lineno}: address record with {len(payload)} bytes')
            value = (payload[0] << 8) | payload[1]
            base = value << 4 if rtype == 0x02 else value << 16
        elif rtype not in (0x03, 0x05):
            raise IhexError(f'line {lineno}: unknown record type 0x{rtype:02x}')
    raise IhexError('no end-of-file record')


@dataclass
class TeensyImage:
    """What :func:`check_teensy40` found in an image (``problems`` empty: a Teensy 4.0 image)."""

    low: int = 0
    high: int = 0  # one past the last byte
    n_bytes: int = 0
    board: str = 'unknown'
    entry: Optional[int] = None
    image_len: Optional[int] = None
    problems: List[str] = field(default_factory=list)

    @property
    def flash_used(self) -> int:
        """Bytes of flash from its start to the image end (what the loader writes)."""
        return self.high - FLASH_START


def _word(data: Dict[int, int], addr: int) -> Optional[int]:
    try:
        return struct.unpack('<I', bytes(data[addr + i] for i in range(4)))[0]
    except KeyError:
        return None


def _in_flash(addr: Optional[int]) -> bool:
    return addr is not None and FLASH_START <= addr < FLASH_START + FLASH_SIZE


def _check_headers(data: Dict[int, int], img: TeensyImage) -> None:
    p = img.problems
    if _word(data, FLASH_START) != FCFB_TAG:
        p.append('no FlexSPI configuration block (tag FCFB) at 0x60000000')
    else:
        chip = _word(data, FLASH_START + 0x50)
        img.board = FLASH_CHIPS.get(chip or 0, f'unknown flash size {chip}')
        if img.board != 'Teensy 4.0':
            p.append(f'FlexSPI flash size 0x{chip or 0:x}: an image for a {img.board}, not a Teensy 4.0')
    if _word(data, IVT_ADDR) != IVT_HEADER:
        p.append('no image vector table (header 0x432000D1) at 0x60001000')
        return
    img.entry = _word(data, IVT_ADDR + 4)
    if not _in_flash(img.entry):
        p.append(f'IVT entry point {img.entry!r:} is not in flash')
    if _word(data, IVT_ADDR + 20) != IVT_ADDR:
        p.append('IVT self pointer is not 0x60001000')
    boot = _word(data, IVT_ADDR + 16)
    if not _in_flash(boot) or _word(data, boot) != FLASH_START:
        p.append('IVT boot data missing or not starting at 0x60000000')
        return
    img.image_len = _word(data, boot + 4)
    if img.image_len is None or img.image_len > FLASH_SIZE or img.image_len < img.flash_used:
        p.append(f'boot data image length {img.image_len} does not cover the image '
                 f'({img.flash_used} bytes) within {FLASH_SIZE}')


def check_teensy40(data: Dict[int, int]) -> TeensyImage:
    """Check that an image is a Teensy 4.0's (module docstring).

    Parameters
    ----------
    data : dict
        Address -> byte (:func:`read_ihex`).

    Returns
    -------
    TeensyImage
        Its extent, board, entry point, and the problems found (none: a Teensy 4.0 image).
    """
    img = TeensyImage()
    if not data:
        img.problems.append('the image is empty')
        return img
    img.low, img.high, img.n_bytes = min(data), max(data) + 1, len(data)
    if not (_in_flash(img.low) and _in_flash(img.high - 1)):
        img.problems.append(f'data at 0x{img.low:08x}..0x{img.high - 1:08x}, outside the flash '
                            f'0x{FLASH_START:08x}..0x{FLASH_START + FLASH_SIZE - 1:08x}')
    _check_headers(data, img)
    return img


# ---------------------------------------------------------------------------------------------- ELF
@dataclass(frozen=True)
class Section:
    """An ELF section: name, address, size, whether it takes memory at run time (SHF_ALLOC)."""

    name: str
    addr: int
    size: int
    alloc: bool
    nobits: bool


def _elf_header(blob: bytes) -> Tuple[int, int, int, int]:
    if blob[:4] != b'\x7fELF' or blob[4] != 1 or blob[5] != 1:
        raise ValueError('not a 32-bit little-endian ELF file')
    shoff, = struct.unpack_from('<I', blob, 0x20)
    shentsize, shnum, shstrndx = struct.unpack_from('<HHH', blob, 0x2E)
    return shoff, shentsize, shnum, shstrndx


def _raw_sections(blob: bytes) -> List[Tuple[int, ...]]:
    shoff, shentsize, shnum, _ = _elf_header(blob)
    # sh_name, sh_type, sh_flags, sh_addr, sh_offset, sh_size, sh_link, sh_info, sh_addralign, sh_entsize
    return [struct.unpack_from('<10I', blob, shoff + i * shentsize) for i in range(shnum)]


def _cstr(blob: bytes, offset: int) -> str:
    return blob[offset:blob.index(b'\0', offset)].decode('ascii', 'replace')


def elf_sections(blob: bytes) -> List[Section]:
    """The sections of a 32-bit little-endian ELF file (an ARM image)."""
    raw = _raw_sections(blob)
    strtab = raw[_elf_header(blob)[3]][4]
    return [Section(_cstr(blob, strtab + s[0]), s[3], s[5], bool(s[2] & 0x2), s[1] == 8) for s in raw]


def elf_symbols(blob: bytes) -> Dict[str, int]:
    """Symbol name -> value of the ELF's symbol table (``.symtab``)."""
    raw = _raw_sections(blob)
    out: Dict[str, int] = {}
    for sh in raw:
        if sh[1] != 2:  # SHT_SYMTAB
            continue
        strtab = raw[sh[6]][4]
        for k in range(sh[5] // 16):
            st_name, st_value = struct.unpack_from('<II', blob, sh[4] + 16 * k)
            if st_name:
                out[_cstr(blob, strtab + st_name)] = st_value
    return out


def _region_bytes(sections: Sequence[Section], region: Tuple[int, int], nobits: Optional[bool] = None) -> int:
    lo, size = region
    return sum(s.size for s in sections if s.alloc and lo <= s.addr < lo + size
               and (nobits is None or s.nobits == nobits))


def memory_use(sections: Sequence[Section], img: TeensyImage) -> Dict[str, int]:
    """Memory use of a Teensy 4.0 image, as Teensyduino's ``teensy_size`` reports it.

    FLASH holds the headers, the code (copied to ITCM at boot, or run from flash) and the initial
    data; RAM1 (FlexRAM, 512 KiB) is ITCM code in 32 KiB banks plus DTCM variables, the rest is
    the stack; RAM2 (OCRAM, 512 KiB) holds DMA buffers, the rest is the heap.
    """
    headers = sum(s.size for s in sections if s.name in ('.text.headers', '.text.csf'))
    itcm = _region_bytes(sections, ITCM)
    itcm_banks = -(-itcm // FLEXRAM_BANK)
    dtcm = _region_bytes(sections, DTCM)
    return {
        'flash_used': img.flash_used, 'flash_headers': headers,
        'flash_code_and_data': img.flash_used - headers, 'flash_free': FLASH_SIZE - img.flash_used,
        'itcm_code': itcm, 'itcm_padding': itcm_banks * FLEXRAM_BANK - itcm,
        'dtcm_data': _region_bytes(sections, DTCM, nobits=False),
        'dtcm_bss': _region_bytes(sections, DTCM, nobits=True),
        'ram1_free_for_stack': ITCM[1] - itcm_banks * FLEXRAM_BANK - dtcm,
        'ocram_used': _region_bytes(sections, OCRAM), 'ocram_free': OCRAM[1] - _region_bytes(sections, OCRAM),
    }


def worst_stack_frames(su_dir: pathlib.Path, only_under: str = '', n: int = 3) -> List[Tuple[int, str]]:
    """The ``n`` largest stack frames in the ``-fstack-usage`` files (``*.su``) under ``su_dir``.

    ``only_under``: keep functions whose source path contains it (the project's files).
    """
    frames: List[Tuple[int, str]] = []
    for su in su_dir.rglob('*.su'):
        for line in su.read_text(encoding='utf-8', errors='replace').splitlines():
            parts = line.split('\t')
            if len(parts) >= 2 and parts[1].isdigit() and only_under in parts[0]:
                frames.append((int(parts[1]), f'{parts[0]} ({parts[2] if len(parts) > 2 else "?"})'))
    return sorted(frames, reverse=True)[:n]


# ---------------------------------------------------------------------------------------------- CLI
def _input_sections(lines: Sequence[str]):
    """``(section name, address, size, file)`` of the linker map's kept input sections.

    GNU ld writes each under "Linker script and memory map" as ``name addr size file`` on one
    line, or the name alone and ``addr size file`` on the next when the name is long; the
    discarded input sections are listed before that heading and are not read.
    """
    name = None
    for line in lines:
        parts = line.split()
        if line.startswith(' .') and len(parts) == 1:
            name = parts[0]
            continue
        if line.startswith(' .') and len(parts) >= 4 and parts[1].startswith('0x') and parts[2].startswith('0x'):
            yield parts[0], int(parts[1], 16), int(parts[2], 16), ' '.join(parts[3:])
        elif name is not None and len(parts) >= 3 and parts[0].startswith('0x') and parts[1].startswith('0x'):
            yield name, int(parts[0], 16), int(parts[1], 16), ' '.join(parts[2:])
        name = None


def archive_use(map_text: str, archives: Sequence[str]) -> Dict[str, Dict[str, int]]:
    """Bytes each archive's members take in the image, from the GNU ld map: ``code`` (.text*, in
    ITCM or flash), ``data`` (.rodata*, .data*: initialised, copied to DTCM at start-up) and
    ``bss`` (.bss*), counting only sections placed at a non-zero size."""
    out = {a: {'code': 0, 'data': 0, 'bss': 0} for a in archives}
    text = map_text.split('Linker script and memory map', 1)
    if len(text) < 2:
        raise ValueError('not a GNU ld map file (no "Linker script and memory map")')
    for name, _addr, size, src in _input_sections(text[1].splitlines()):
        archive = src.split('(', 1)[0].rsplit('/', 1)[-1]
        if archive not in out or size == 0:
            continue
        kind = ('code' if name.startswith('.text') else 'bss' if name.startswith('.bss')
                else 'data' if name.startswith(('.rodata', '.data')) else None)
        if kind:
            out[archive][kind] += size
    return out


def _load_hex(path: str) -> Dict[int, int]:
    try:
        # latin-1 reads any byte: a binary or UTF-8 file fails as "not Intel HEX", naming its line
        return read_ihex(pathlib.Path(path).read_text(encoding='latin-1'))
    except OSError as exc:
        raise IhexError(f'{path}: cannot read: {exc}') from None
    except IhexError as exc:
        raise IhexError(f'{path}: not Intel HEX: {exc}') from None


def _print_check(path: str, img: TeensyImage) -> None:
    print(f'{PROG}: {path}: {img.n_bytes} bytes at 0x{img.low:08x}..0x{max(img.high - 1, 0):08x}, '
          f'{img.board}, entry '
          + (f'0x{img.entry:08x}' if img.entry is not None else 'none')
          + f'; flash {img.flash_used} of {FLASH_SIZE} bytes ({100.0 * img.flash_used / FLASH_SIZE:.1f} %)')


def _report(args: argparse.Namespace, img: TeensyImage) -> None:
    m = memory_use(elf_sections(pathlib.Path(args.elf).read_bytes()), img)
    print(f'{PROG}: memory use on a Teensy 4.0 ({args.elf}):')
    print(f"  FLASH: code+data {m['flash_code_and_data']}, headers {m['flash_headers']}, "
          f"free {m['flash_free']} of {FLASH_SIZE}")
    print(f"  RAM1 (ITCM+DTCM): code {m['itcm_code']} (+{m['itcm_padding']} padding to 32 KiB banks), "
          f"variables {m['dtcm_data']} data + {m['dtcm_bss']} bss, free for the stack {m['ram1_free_for_stack']}")
    print(f"  RAM2 (OCRAM): variables {m['ocram_used']}, free for malloc/new {m['ocram_free']}")
    if args.map and args.parts:
        use = archive_use(pathlib.Path(args.map).read_text(encoding='utf-8', errors='replace'), args.parts.split(','))
        for archive, u in use.items():
            print(f"  of which {archive}: code {u['code']}, data {u['data']}, bss {u['bss']}")
    if args.stack_usage:
        for size, where in worst_stack_frames(pathlib.Path(args.stack_usage), args.stack_filter):
            print(f'  stack frame {size:5d} B  {where}')


def main(args: Optional[Sequence[str]] = None) -> int:
    """``check FILE.hex`` or ``report FILE.elf FILE.hex``; exit 0 for a Teensy 4.0 image.

    Exit 1 when the image parses but is not a Teensy 4.0's (the reasons on one line), 2 when the
    file cannot be read or is not Intel HEX.
    """
    parser = argparse.ArgumentParser(prog=PROG, description=__doc__.split('\n')[0])
    sub = parser.add_subparsers(dest='cmd', required=True)
    check = sub.add_parser('check', help='check a .hex without flashing it')
    check.add_argument('hex')
    report = sub.add_parser('report', help='check the .hex and print the memory use from the .elf')
    report.add_argument('elf')
    report.add_argument('hex')
    report.add_argument('--stack-usage', default='', help='folder of -fstack-usage *.su files')
    report.add_argument('--stack-filter', default='', help='only frames of source paths containing this')
    report.add_argument('--map', default='', help='the GNU ld map of the image (for --parts)')
    report.add_argument('--parts', default='', help='comma-separated archives whose share to print (libx.a,...)')
    ns = parser.parse_args(args)
    try:
        img = check_teensy40(_load_hex(ns.hex))
        _print_check(ns.hex, img)
        if ns.cmd == 'report':
            _report(ns, img)
    except (IhexError, OSError, ValueError) as exc:
        print(f'{PROG}: error: {exc}', file=sys.stderr)
        return 2
    if img.problems:
        print(f'{PROG}: error: {ns.hex} is not a Teensy 4.0 image: ' + '; '.join(img.problems), file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
