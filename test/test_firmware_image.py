"""The Teensy 4.0 image: rfpt_tools.fw_image on made images (unit), and the real build (install).

The install-lane tests run ``scripts/build-firmware.sh`` against a Teensy 4 core (``TEENSY_CORE_DIR``, else
the pinned snapshot that CI lays beside the checkout, ``shared/third_party/teensy-cores/teensy4`` next to
the project folder, else where Teensyduino, arduino-cli or PlatformIO put one) and check the ``.hex`` and
``.elf`` it produced: what ``teensy_loader_cli`` would flash.
"""
from __future__ import annotations

import os
import pathlib
import shutil
import struct
import subprocess

import pytest

from rfpt_tools import fw_image

ROOT = pathlib.Path(__file__).resolve().parents[1]
OUT = ROOT / 'build' / 'firmware-teensy40'
SNAPSHOT = ROOT.parent / 'shared' / 'third_party' / 'teensy-cores' / 'teensy4'

pytestmark = pytest.mark.unit


# ------------------------------------------------------------------------------------- made images
def ihex(data: dict[int, int], rows: int = 16) -> str:
    """Intel HEX of an address -> byte map: type 04 records for each 64 KiB page, type 00 rows, EOF."""
    lines, page = [], None

    def record(rtype: int, offset: int, payload: bytes) -> str:
        raw = bytes([len(payload), offset >> 8, offset & 0xFF, rtype]) + payload
        return ':' + (raw + bytes([-sum(raw) & 0xFF])).hex().upper()

    addrs = sorted(data)
    i = 0
    while i < len(addrs):
        start = addrs[i]
        if start >> 16 != page:
            page = start >> 16
            lines.append(record(0x04, 0, struct.pack('>H', page)))
        run = [data[start]]
        while (i + len(run) < len(addrs) and len(run) < rows and addrs[i + len(run)] == start + len(run)
               and (start + len(run)) >> 16 == page):
            run.append(data[start + len(run)])
        lines.append(record(0x00, start & 0xFFFF, bytes(run)))
        i += len(run)
    return '\n'.join(lines + [record(0x01, 0, b'')]) + '\n'


def put(data: dict[int, int], addr: int, *words: int) -> None:
    for k, w in enumerate(words):
        for j, b in enumerate(struct.pack('<I', w)):
            data[addr + 4 * k + j] = b


def teensy40_image(n_code: int = 256, flash_chip: int = 0x0020_0000) -> dict[int, int]:
    """The headers a Teensy 4 core's bootdata.c puts at the flash start, and ``n_code`` bytes of code."""
    data: dict[int, int] = {}
    start, ivt = fw_image.FLASH_START, fw_image.IVT_ADDR
    code = ivt + 0x100
    put(data, start, fw_image.FCFB_TAG)
    put(data, start + 0x50, flash_chip)
    # IVT: header, entry, reserved, DCD, boot data, self, CSF, reserved
    put(data, ivt, fw_image.IVT_HEADER, code | 1, 0, 0, ivt + 0x20, ivt, 0, 0)
    put(data, ivt + 0x20, start, code + n_code - start, 0)  # boot data: start, length, plugin
    for k in range(n_code):
        data[code + k] = k & 0xFF
    return data


def test_a_teensy40_image_passes_and_reads_back_byte_for_byte():
    data = teensy40_image()
    assert fw_image.read_ihex(ihex(data)) == data
    img = fw_image.check_teensy40(data)
    assert img.problems == []
    assert (img.board, img.entry, img.low) == ('Teensy 4.0', fw_image.IVT_ADDR + 0x101, fw_image.FLASH_START)
    assert img.flash_used == fw_image.IVT_ADDR + 0x100 + 256 - fw_image.FLASH_START


@pytest.mark.parametrize('spoil, reason', [
    (lambda d: put(d, fw_image.FLASH_START + 0x50, 0x0080_0000), 'Teensy 4.1, not a Teensy 4.0'),
    (lambda d: put(d, fw_image.FLASH_START, 0), 'no FlexSPI configuration block'),
    (lambda d: put(d, fw_image.IVT_ADDR, 0), 'no image vector table'),
    (lambda d: put(d, fw_image.IVT_ADDR + 4, 0x2000_0001), 'entry point'),
    (lambda d: put(d, fw_image.IVT_ADDR + 0x24, 16), 'does not cover the image'),
    (lambda d: d.update({0x2000_0000: 0}), 'outside the flash'),
    (lambda d: d.update({fw_image.FLASH_START + fw_image.FLASH_SIZE: 0}), 'outside the flash'),
])
def test_an_image_that_is_not_a_teensy40s_says_why(spoil, reason):
    data = teensy40_image()
    spoil(data)
    problems = fw_image.check_teensy40(data).problems
    assert any(reason in p for p in problems), problems


def flip_a_data_digit(lines: list[str]) -> None:
    lines[1] = lines[1][:9] + ('1' if lines[1][9] == '0' else '0') + lines[1][10:]


@pytest.mark.parametrize('edit, message', [
    (lambda ls: ls.__setitem__(0, ls[0][1:]), 'line 1: no start code'),
    (flip_a_data_digit, 'line 2: checksum mismatch'),
    (lambda ls: ls.pop(), 'no end-of-file record'),
    (lambda ls: ls.insert(2, ls[1]), 'line 3: address 0x60000000 written twice'),
    (lambda ls: ls.__setitem__(1, ':0Z' + ls[1][3:]), 'line 2: not hexadecimal'),
    (lambda ls: ls.__setitem__(1, ls[1][:-4] + ls[1][-2:]), 'line 2: length field'),
])
def test_malformed_intel_hex_is_refused_naming_the_line(edit, message):
    lines = ihex(teensy40_image(n_code=8)).splitlines()
    edit(lines)
    with pytest.raises(fw_image.IhexError, match=message):
        fw_image.read_ihex('\n'.join(lines))


def test_check_exit_status_is_0_1_2(tmp_path, capsys):
    good, t41, junk = tmp_path / 'good.hex', tmp_path / 't41.hex', tmp_path / 'junk.hex'
    good.write_text(ihex(teensy40_image()))
    t41.write_text(ihex(teensy40_image(flash_chip=0x0080_0000)))
    junk.write_bytes(b'\x7fELF\x01\x01')
    assert fw_image.main(['check', str(good)]) == 0
    assert 'Teensy 4.0, entry 0x60001101' in capsys.readouterr().out
    assert fw_image.main(['check', str(t41)]) == 1
    assert 'is not a Teensy 4.0 image' in capsys.readouterr().err
    assert fw_image.main(['check', str(junk)]) == 2
    assert 'not Intel HEX: line 1' in capsys.readouterr().err


# ------------------------------------------------------------------------------------ the real build
def teensy_core() -> str:
    """The Teensy 4 core folder the build uses, or a skip naming where it looked."""
    if os.environ.get('TEENSY_CORE_DIR'):
        return os.environ['TEENSY_CORE_DIR']
    if (SNAPSHOT / 'imxrt1062.ld').exists():
        return str(SNAPSHOT)
    found = subprocess.run([str(ROOT / 'scripts' / 'build-firmware.sh'), '--find-core'],
                           capture_output=True, text=True, timeout=60)
    if found.returncode != 0:
        pytest.skip(f'no Teensy 4 core: not in TEENSY_CORE_DIR, {SNAPSHOT}, nor {found.stderr.strip()}')
    return found.stdout.strip()


@pytest.fixture(scope='module')
def build():
    """``scripts/build-firmware.sh --core DIR``: its output (rebuilds only what changed)."""
    proc = subprocess.run([str(ROOT / 'scripts' / 'build-firmware.sh'), '--core', teensy_core()],
                          capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-4000:]
    return proc.stdout + proc.stderr


@pytest.mark.install
def test_the_build_makes_a_teensy40_hex_and_reports_its_memory_use(build):
    # warnings in the project's files are errors (firmware/teensy/CMakeLists.txt: -Werror): none in the log
    assert not [ln for ln in build.splitlines() if 'warning:' in ln and '/firmware/' in ln]
    for line in ('Teensy 4.0, entry 0x6000', 'FLASH: code+data', 'RAM1 (ITCM+DTCM)', 'RAM2 (OCRAM)',
                 'stack frame', 'teensy_loader_cli --mcu=TEENSY40 -w -v'):
        assert line in build, line
    img = fw_image.check_teensy40(fw_image.read_ihex((OUT / 'rfpt_teensy.hex').read_text()))
    assert img.problems == []
    assert img.board == 'Teensy 4.0'
    assert fw_image.FLASH_START < img.entry < fw_image.FLASH_START + fw_image.FLASH_SIZE
    # 31744 bytes measured (the sketch, the firmware core, the Teensy 4 core at its pinned commit)
    assert 8 * 1024 < img.flash_used < fw_image.FLASH_SIZE


@pytest.mark.install
def test_the_elf_holds_the_sketch_the_core_tick_and_the_teensy_core(build):
    symbols = fw_image.elf_symbols((OUT / 'rfpt_teensy.elf').read_bytes())
    # the sketch, the firmware core's 1 kHz tick and receive path, the Teensy core's start-up and clocks
    for name in ('setup', 'loop', '_ZN7rfpt_fw8Firmware4tickEv', 'ResetHandler', 'systick_isr', 'micros',
                 'analogWriteFrequency', 'usb_serial_write'):
        assert name in symbols, name
    # the IVT's entry point is the core's ResetHandler (a Thumb address: bit 0 set, in the ELF too)
    assert symbols['ResetHandler'] == fw_image.check_teensy40(
        fw_image.read_ihex((OUT / 'rfpt_teensy.hex').read_text())).entry
    assert any(n.startswith('_ZN13IntervalTimer') for n in symbols)


@pytest.mark.install
def test_check_reads_the_built_hex_without_flashing(build):
    proc = subprocess.run([str(ROOT / 'scripts' / 'build-firmware.sh'), '--check', str(OUT / 'rfpt_teensy.hex')],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert 'Teensy 4.0' in proc.stdout and f'of {fw_image.FLASH_SIZE} bytes' in proc.stdout


@pytest.mark.install
def test_teensy_loader_cli_reads_the_built_hex(build):
    # what the loader does before it looks for a board: parse the file and size it against the MCU
    if not shutil.which('teensy_loader_cli'):
        pytest.skip('teensy_loader_cli not installed (scripts/apt-install.sh setup flash)')
    hex_path = OUT / 'rfpt_teensy.hex'
    proc = subprocess.run(['teensy_loader_cli', '--mcu=TEENSY40', '-v', str(hex_path)], capture_output=True,
                          text=True, timeout=60)
    n_bytes = fw_image.check_teensy40(fw_image.read_ihex(hex_path.read_text())).n_bytes
    assert f'{n_bytes} bytes' in proc.stdout, proc.stdout + proc.stderr   # then: no board here


def test_archive_use_reads_the_kept_input_sections_of_a_map():
    m = '\n'.join([
        'Discarded input sections',
        ' .text._ZN3foo3barEv',
        '                0x00000000       0x40 librfpt_ctrl_core.a(controller.cpp.obj)',
        '',
        'Memory Configuration',
        'Linker script and memory map',
        ' .text._ZN9rfpt_core10Controller4stepEdddd',
        '                0x00000120      0x8a4 /b/librfpt_ctrl_core.a(controller.cpp.obj)',
        ' .text.rfpt_ctrl_step',
        '                0x000009c4        0x8 librfpt_ctrl_core.a(capi.cpp.obj)',
        ' .rodata.kNames 0x20000100       0x30 librfpt_ctrl_core.a(capi.cpp.obj)',
        ' .bss           0x20001000        0x0 librfpt_ctrl_core.a(capi.cpp.obj)',
        ' .bss._ZN12_GLOBAL__N_16g_ctrlE',
        '                0x20002000     0x5040 CMakeFiles/rfpt_teensy.elf.dir/rfpt_teensy/rfpt_teensy.ino.obj',
        ' .text.sin      0x00002000      0x1b0 /usr/lib/arm-none-eabi/newlib/thumb/v7e-m+dp/hard/libm.a(libm_a-s_sin.o)',
        ' *(.text*)',
    ])
    use = fw_image.archive_use(m, ['librfpt_ctrl_core.a', 'rfpt_teensy.ino.obj', 'libm.a', 'libnone.a'])
    assert use['librfpt_ctrl_core.a'] == {'code': 0x8a4 + 0x8, 'data': 0x30, 'bss': 0}
    assert use['rfpt_teensy.ino.obj'] == {'code': 0, 'data': 0, 'bss': 0x5040}
    assert use['libm.a'] == {'code': 0x1b0, 'data': 0, 'bss': 0}
    assert use['libnone.a'] == {'code': 0, 'data': 0, 'bss': 0}
    with pytest.raises(ValueError, match='not a GNU ld map'):
        fw_image.archive_use('nothing here', ['libm.a'])
