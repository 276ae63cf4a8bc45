"""Model zips are refused from their directory when a member is too large or there are
too many members, before anything is decompressed (issue 23, item 4)."""

from __future__ import annotations

import resource
import zipfile

import pytest

pytest.importorskip("stable_baselines3")

from amr_gym.baselines import sb3_zip  # noqa: E402
from amr_gym.baselines.loader import EntryError, load_entry  # noqa: E402
from amr_gym.baselines.ppo import SHIPPED_MODEL, load_model  # noqa: E402
from amr_gym.baselines.sb3_zip import ZipLimitError, check_zip_limits  # noqa: E402

#: The bomb's ``data``: the shipped model's JSON followed by this many spaces (still JSON).
BOMB_PADDING = sb3_zip.MAX_MEMBER_BYTES + 2**20


def _deflated_bomb(tmp_path):
    """The shipped zip with its ``data`` member followed by :data:`BOMB_PADDING` spaces
    (still JSON, so a reader that trusts the zip would decompress and parse it whole),
    deflated: about 1 KB on disk per MB inside.
    """
    path = tmp_path / "bomb.zip"
    chunk = b" " * 2**20
    with (
        zipfile.ZipFile(SHIPPED_MODEL) as src,
        zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED, compresslevel=9) as out,
    ):
        for item in src.infolist():
            content = src.read(item.filename)
            if item.filename != "data":
                out.writestr(item.filename, content)
                continue
            with out.open("data", "w", force_zip64=True) as member:
                member.write(content)
                for _ in range(BOMB_PADDING // len(chunk)):
                    member.write(chunk)
    return path


@pytest.fixture(scope="module")
def bomb(tmp_path_factory):
    return _deflated_bomb(tmp_path_factory.mktemp("bomb"))


def test_the_bomb_is_small_on_disk_and_huge_inside(bomb):
    assert bomb.stat().st_size < 2 * 2**20
    with zipfile.ZipFile(bomb) as archive:
        assert archive.getinfo("data").file_size > sb3_zip.MAX_MEMBER_BYTES


def test_a_decompression_bomb_is_refused_before_it_is_read(bomb):
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # KiB on Linux
    with pytest.raises(
        ZipLimitError, match=r"member .data. decompresses to 26\d,\d{3},\d{3} bytes"
    ):
        load_model(bomb)
    with pytest.raises(ZipLimitError, match="a decompression bomb"):
        load_model(bomb, unsafe=True)  # SB3's own loader is not reached either
    with pytest.raises(EntryError, match="more than the limit of 268,435,456 bytes per member"):
        load_entry(str(bomb))
    grown_mb = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before) / 1024
    assert grown_mb < 64, f"loading the bomb grew the peak memory by {grown_mb:.0f} MB"


def test_too_many_members_are_refused(tmp_path):
    path = tmp_path / "many.zip"
    with zipfile.ZipFile(SHIPPED_MODEL) as src, zipfile.ZipFile(path, "w") as out:
        for item in src.infolist():
            out.writestr(item.filename, src.read(item.filename))
        for i in range(sb3_zip.MAX_ZIP_MEMBERS):
            out.writestr(f"extra_{i}", b"")
    with pytest.raises(ZipLimitError, match=r"70 members in the zip, more than the 64"):
        load_model(path)


def test_the_total_is_limited_too(tmp_path, monkeypatch):
    monkeypatch.setattr(sb3_zip, "MAX_ZIP_BYTES", 100_000)
    with pytest.raises(ZipLimitError, match=r"decompress to 169,317 bytes in all"):
        check_zip_limits(SHIPPED_MODEL)


def test_the_shipped_models_are_within_the_limits():
    from amr_gym.baselines.learned import SHIPPED

    for path in [SHIPPED_MODEL, *SHIPPED.values()]:
        check_zip_limits(path)
