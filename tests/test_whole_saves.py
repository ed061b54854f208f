"""A save is whole or absent (issue 33, items 3-5): cut short anywhere it leaves the previous save loadable,
a file changed by anything else is refused, a full disk is said plainly, and one process writes at a time."""

from __future__ import annotations

import copy
import errno
import json
import os
import signal
import subprocess
import sys
import time

import pytest

from survive import Survive
from survive import serialization as saving
from survive.folder_lock import LOCK_FILE, FolderBusyError, FolderLock
from survive.serialization import AGENT_JSON, MEMORY, WEIGHTS, AgentFileError, SaveError


@pytest.fixture
def two_saves(trained_agent):
    """The trained agent and a copy that learned 40 steps more: two saves that differ in every file."""
    later = copy.deepcopy(trained_agent)
    later.learn(40, reset_num_timesteps=False)
    return trained_agent, later


class Killed(BaseException):
    """Stands for the process dying at that moment: nothing after it runs, no cleanup either."""


def _killed_after(monkeypatch, calls: int) -> None:
    """The save dies at its ``calls``-th file move (os.replace), before that move."""
    real, seen = os.replace, []

    def replace(source, target):
        seen.append(target)
        if len(seen) > calls:
            raise Killed
        real(source, target)

    monkeypatch.setattr(saving.os, "replace", replace)


@pytest.mark.parametrize("moves", [0, 1, 2, 3, 4])
def test_a_save_cut_short_at_any_move_loads_as_the_previous_save_and_the_next_save_is_whole(
    two_saves, tmp_path, monkeypatch, moves
):
    before, after = two_saves
    folder = before.save(tmp_path / "agent")
    with monkeypatch.context() as patched:
        _killed_after(patched, moves)
        with pytest.raises(Killed):
            after.save(folder)
    # 5 moves in all (each data file to .previous, the new one in place, then agent.json): any cut
    # before the last leaves agent.json the old one, and the old files where the manifest finds them
    assert Survive.load(folder).num_timesteps == before.num_timesteps
    after.save(folder)
    assert Survive.load(folder).num_timesteps == after.num_timesteps
    assert sorted(p.name for p in folder.iterdir()) == sorted([AGENT_JSON, WEIGHTS, MEMORY])


def test_two_saves_cut_short_in_a_row_still_leave_the_first_loadable(two_saves, tmp_path, monkeypatch):
    before, after = two_saves
    folder = before.save(tmp_path / "agent")
    for _ in range(2):  # the second finds the first's orphan files in place, and the old ones kept aside
        with monkeypatch.context() as patched:
            _killed_after(patched, 3)
            with pytest.raises(Killed):
                after.save(folder)
    assert Survive.load(folder).num_timesteps == before.num_timesteps


def test_a_flipped_byte_or_another_saves_file_is_refused_not_loaded_as_a_mix(two_saves, tmp_path):
    before, after = two_saves
    folder, other = before.save(tmp_path / "a"), after.save(tmp_path / "b")
    (folder / MEMORY).write_bytes((other / MEMORY).read_bytes())  # the weights old, the memory new
    with pytest.raises(AgentFileError, match="memory.safetensors does not match the size and SHA-256"):
        Survive.load(folder)
    raw = bytearray((other / WEIGHTS).read_bytes())
    raw[len(raw) // 2] ^= 0x01
    (other / WEIGHTS).write_bytes(bytes(raw))
    with pytest.raises(AgentFileError, match="weights.safetensors does not match"):
        Survive.load(other)


def test_a_full_disk_says_what_failed_and_what_the_save_needs_and_leaves_the_previous_save(
    two_saves, tmp_path, monkeypatch
):
    before, after = two_saves
    folder = before.save(tmp_path / "agent")
    real_open, opened = open, []

    def filling(path, mode="r", *args, **kwargs):
        if "w" in mode and str(path).endswith(".tmp"):
            opened.append(path)
            if len(opened) == 2:  # the disk fills while the memory is written
                raise OSError(errno.ENOSPC, "No space left on device")
        return real_open(path, mode, *args, **kwargs)

    monkeypatch.setattr("builtins.open", filling)
    with pytest.raises(
        SaveError,
        match=r"writing memory.safetensors failed \(No space left on device\); the save "
        r"needs [\d,]+ bytes and [\d,]+ are free; nothing was changed there",
    ) as error:
        after.save(folder)
    monkeypatch.undo()
    assert error.value.errno == errno.ENOSPC
    assert isinstance(error.value, OSError)
    assert sorted(p.name for p in folder.iterdir()) == sorted([AGENT_JSON, WEIGHTS, MEMORY])  # no .tmp left
    assert Survive.load(folder).num_timesteps == before.num_timesteps


def test_temporary_files_of_a_killed_save_are_cleared_by_the_next(trained_agent, tmp_path):
    folder = trained_agent.save(tmp_path / "agent")
    (folder / ".weights.safetensors.123-abcd.tmp").write_bytes(b"\0" * 100)
    trained_agent.save(folder)
    assert sorted(p.name for p in folder.iterdir()) == sorted([AGENT_JSON, WEIGHTS, MEMORY])


HOLDER = """
import sys, time
from pathlib import Path
from survive.folder_lock import FolderLock
with FolderLock(Path(sys.argv[1])):
    print("locked", flush=True)
    time.sleep(60)
"""


def _holding(folder):
    holder = subprocess.Popen([sys.executable, "-c", HOLDER, str(folder)], stdout=subprocess.PIPE, text=True)
    assert holder.stdout.readline().strip() == "locked"
    return holder


def test_a_second_writer_is_refused_naming_the_holder_and_a_killed_holder_frees_the_folder(trained_agent, tmp_path):
    folder = trained_agent.save(tmp_path / "agent")
    holder = _holding(folder)
    try:
        with pytest.raises(FolderBusyError, match=rf"being written by another process \(PID {holder.pid}\)"):
            trained_agent.save(folder)
    finally:
        holder.send_signal(signal.SIGKILL)  # kill -9: the kernel releases the lock
        holder.wait()
    assert (folder / LOCK_FILE).exists()  # a killed holder leaves its file, holding nothing
    trained_agent.save(folder)
    assert not (folder / LOCK_FILE).exists()
    assert Survive.load(folder).num_timesteps == trained_agent.num_timesteps


def test_a_lock_is_one_writers_even_within_one_process(tmp_path):
    with FolderLock(tmp_path), pytest.raises(FolderBusyError, match=str(os.getpid())):
        with FolderLock(tmp_path):
            pass
    with FolderLock(tmp_path):  # released: taken again
        assert (tmp_path / LOCK_FILE).read_text().strip() == str(os.getpid())


def test_a_load_while_another_process_saves_sees_one_whole_save(two_saves, tmp_path):
    before, after = two_saves
    folder = before.save(tmp_path / "agent")
    (tmp_path / "later").mkdir()
    after.save(tmp_path / "later")
    saver = subprocess.Popen(
        [sys.executable, "-c", SAVER, str(tmp_path / "a_copy"), str(tmp_path / "later"), str(folder)],
    )
    counts = set()
    try:
        deadline = time.monotonic() + 20
        while saver.poll() is None and time.monotonic() < deadline:
            counts.add(Survive.load(folder, open_env=False).num_timesteps)
    finally:
        saver.kill()
        saver.wait()
    assert counts <= {before.num_timesteps, after.num_timesteps}
    assert counts


SAVER = """
import sys, time
from pathlib import Path
from survive import Survive
early, late = Survive.load(Path(sys.argv[3]), open_env=False), Survive.load(Path(sys.argv[2]), open_env=False)
for i in range(16):
    (late if i % 2 else early).save(Path(sys.argv[3]))
    time.sleep(0.02)
"""


def test_a_save_from_before_the_manifest_still_loads(trained_agent, tmp_path):
    folder = trained_agent.save(tmp_path / "agent")
    meta = json.loads((folder / AGENT_JSON).read_text())
    del meta["files"]
    (folder / AGENT_JSON).write_text(json.dumps(meta))
    assert Survive.load(folder).num_timesteps == trained_agent.num_timesteps
    meta["files"] = []
    (folder / AGENT_JSON).write_text(json.dumps(meta))
    with pytest.raises(AgentFileError, match="files must list weights.safetensors and memory.safetensors"):
        Survive.load(folder)


def test_a_load_reads_a_changing_folder_again_up_to_its_attempts_then_calls_it_damaged(
    trained_agent, tmp_path, monkeypatch
):
    folder = trained_agent.save(tmp_path / "agent")
    real, calls = saving._named_copies, []
    monkeypatch.setattr(saving.time, "sleep", lambda seconds: None)

    def unlucky(failures):
        def named(*args, **kwargs):  # a save lands between each read of the manifest and of the files
            calls.append(1)
            return {} if len(calls) <= failures else real(*args, **kwargs)

        return named

    monkeypatch.setattr(saving, "_named_copies", unlucky(saving.READ_ATTEMPTS - 1))
    assert Survive.load(folder).num_timesteps == trained_agent.num_timesteps  # the last attempt reads it
    calls.clear()
    reads, read_meta = [], saving._read_meta
    monkeypatch.setattr(saving, "_read_meta", lambda file: reads.append(file) or read_meta(file))
    monkeypatch.setattr(saving, "_named_copies", unlucky(saving.READ_ATTEMPTS))
    with pytest.raises(AgentFileError, match="do not match the size and SHA-256"):
        Survive.load(folder)
    assert len(calls) == saving.READ_ATTEMPTS
    assert len(reads) == saving.READ_ATTEMPTS  # the manifest read afresh before every attempt


def test_a_lock_file_removed_by_hand_while_held_is_no_error_at_release(tmp_path):
    with FolderLock(tmp_path):
        (tmp_path / LOCK_FILE).unlink()
    with FolderLock(tmp_path):  # and the folder can be locked again
        pass
