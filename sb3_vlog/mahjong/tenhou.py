"""Read Tenhou game logs and replay them into transitions.

A Tenhou log is mjlog XML (``<mjloggm ver="2.3"> ... </mjloggm>``), plain or gzip-compressed,
under any file name. :func:`replay_log` reads one, checks its rule set from the ``type`` attribute
of its ``<GO>`` element, and replays it with pymahjong's own Tenhou replayer
(:class:`pymahjong.tenhou_paipu_check.PaipuReplay`, which drives ``MahjongPyWrapper.PaipuReplayer``
and checks every hand's scores against the log). We hook the replayer's ``make_selection``: before
each selection the acting player's observations (pymahjong's V1 encoding, the same as
``MahjongEnv.get_obs`` / ``get_oracle_obs``) and legal actions (``encv1_encode_action``) are read,
and the selected option is mapped to the 54-action layout of ``MahjongEnv``.

As in ``MahjongEnv``, riichi is two decisions: choosing a discard, then (when that tile allows
riichi) riichi or not. A riichi discard from the log becomes the discard followed by ``RIICHI``; a
plain discard of a tile that would have allowed riichi becomes the discard followed by
``PASS_RIICHI``.

Logs that cannot be used raise :class:`LogSkipped` with a :class:`SkipReason`. A log's decompressed
size is capped (:data:`DEFAULT_MAX_LOG_BYTES`), so a small file that expands to gigabytes is
skipped before it is read into memory. A game's identity (:func:`game_identity`) is its parsed XML
(elements and attributes), so two copies that differ only in encoding details (a BOM, whitespace,
a trailing newline, gzip or not) are the same game.
"""

from __future__ import annotations

import contextlib
import hashlib
import itertools
import os
import tempfile
import types
import xml.etree.ElementTree as ET
import zlib
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from enum import Enum
from pathlib import Path
from typing import Any

import MahjongPyWrapper as mp
import numpy as np
from pymahjong import tenhou_paipu_check

from sb3_vlog.mahjong import actions as A
from sb3_vlog.mahjong.records import GameRecorder, GameRecords


class SkipReason(str, Enum):
    """Why a file was not used."""

    NOT_A_LOG = "not-a-log"
    """neither XML nor gzip (e.g. a README next to the logs)"""
    CORRUPT = "corrupt"
    """unreadable, truncated or malformed XML, or a log element the replayer does not know"""
    THREE_PLAYER = "three-player"
    """a three-player (sanma) game; pymahjong plays four-player mahjong only"""
    UNSUPPORTED = "unsupported-rules"
    """a four-player rule set pymahjong does not implement (no red fives, no open tanyao, ...)"""
    REPLAY_MISMATCH = "replay-mismatch"
    """the engine disagrees with the log (an action it refuses, other scores, a hand that does not end)"""
    DUPLICATE = "duplicate"
    """the same game (the same parsed XML: elements and attributes) as a file already used, or a part
    of it (a copy cut between hands: hands already used)"""
    NO_HANDS = "no-hands"
    """a valid log without a single hand"""
    TOO_LARGE = "too-large"
    """the file, or its decompressed content, is larger than the size cap"""
    NOT_A_FILE = "not-a-file"
    """a directory entry that is not a regular file: a named pipe (FIFO), a socket, a device, a
    broken symbolic link or a link to a directory (never opened)"""


DEFAULT_MAX_LOG_BYTES = 64 << 20
"""The largest (decompressed) log read: 64 MiB. A Tenhou game log is about 20-100 KB."""


class LogSkipped(Exception):
    """
    A log that cannot be used.

    :param reason: the category
    :param detail: what exactly is wrong
    """

    def __init__(self, reason: SkipReason, detail: str) -> None:
        super().__init__(f"{reason.value}: {detail}")
        self.reason = reason
        self.detail = detail


# Bits of the GO element's ``type`` attribute (Tenhou's documented lobby flags).
GO_VS_HUMAN = 0x01
GO_NO_RED = 0x02
GO_NO_KUITAN = 0x04
GO_HANCHAN = 0x08
GO_THREE_PLAYER = 0x10
GO_TOKUJOU = 0x20
GO_FAST = 0x40
GO_JOUKYUU = 0x80
_KNOWN_BITS = 0xFF


@dataclass(frozen=True)
class GameRules:
    """
    The rule set of a log, from its ``<GO type=...>`` attribute.

    :param type_flags: the raw attribute
    """

    type_flags: int

    @property
    def three_player(self) -> bool:
        return bool(self.type_flags & GO_THREE_PLAYER)

    @property
    def red_fives(self) -> bool:
        return not self.type_flags & GO_NO_RED

    @property
    def kuitan(self) -> bool:
        return not self.type_flags & GO_NO_KUITAN

    @property
    def hanchan(self) -> bool:
        return bool(self.type_flags & GO_HANCHAN)

    def check_supported(self) -> None:
        """
        :raises LogSkipped: for three-player games and rules pymahjong does not play
        """
        if self.three_player:
            raise LogSkipped(
                SkipReason.THREE_PLAYER, f"GO type {self.type_flags} (0x{self.type_flags:x}) has the 3-player bit"
            )
        problems = []
        if not self.type_flags & GO_VS_HUMAN:
            problems.append("not a game between human players (bit 0x01 unset)")
        if not self.red_fives:
            problems.append("no red fives (pymahjong always plays with them)")
        if not self.kuitan:
            problems.append("no open tanyao (pymahjong allows it)")
        if self.type_flags & ~_KNOWN_BITS:
            problems.append(f"unknown rule flags 0x{self.type_flags & ~_KNOWN_BITS:x}")
        if problems:
            raise LogSkipped(
                SkipReason.UNSUPPORTED, f"GO type {self.type_flags} (0x{self.type_flags:x}): " + "; ".join(problems)
            )

    def replayer_type(self) -> int:
        """
        The type value to show pymahjong's replayer, which only accepts Tokujou/Houou non-fast
        games; room and speed do not change the rules, so those bits are set to values it accepts.
        """
        return (self.type_flags & GO_HANCHAN) | GO_VS_HUMAN | GO_TOKUJOU | GO_JOUKYUU


def _gunzip(data: bytes, max_bytes: int) -> bytes:
    """Decompress every gzip member of ``data``, stopping as soon as the output would pass ``max_bytes``."""
    out = bytearray()
    rest = data
    while rest:
        stream = zlib.decompressobj(wbits=31)  # one gzip member
        chunk = stream.decompress(rest, max_bytes + 1 - len(out))
        out += chunk
        if len(out) > max_bytes:
            raise LogSkipped(SkipReason.TOO_LARGE, f"more than {max_bytes:,} bytes once decompressed (the cap)")
        if not stream.eof:  # below the output limit, so all the input was read: the stream is cut short
            raise EOFError("compressed file ended before the end-of-stream marker was reached")
        rest = stream.unused_data.lstrip(b"\x00")  # the next member, if any (gzip pads with zeros)
    return bytes(out)


def read_log_bytes(path: str | os.PathLike[str], max_bytes: int = DEFAULT_MAX_LOG_BYTES) -> bytes:
    """
    The XML text of a log file, decompressed when it is gzip (detected by content, not name).

    :param path: the file
    :param max_bytes: the largest file, and the largest decompressed content, that is read
    :raises LogSkipped: ``NOT_A_LOG`` for other content, ``CORRUPT`` for a broken gzip stream,
        ``TOO_LARGE`` beyond ``max_bytes``
    """
    try:
        size = os.stat(path).st_size
        if size > max_bytes:
            raise LogSkipped(SkipReason.TOO_LARGE, f"{size:,} bytes, more than the cap of {max_bytes:,}")
        data = Path(path).read_bytes()
    except OSError as err:
        raise LogSkipped(SkipReason.CORRUPT, f"cannot read the file: {err}") from None
    if data[:2] == b"\x1f\x8b":
        try:
            data = _gunzip(data, max_bytes)
        except (OSError, EOFError, zlib.error) as err:
            raise LogSkipped(SkipReason.CORRUPT, f"broken gzip data: {err}") from None
    head = data[:256].lstrip(b"\xef\xbb\xbf \t\r\n")
    if not head.startswith(b"<"):
        raise LogSkipped(SkipReason.NOT_A_LOG, "neither mjlog XML nor gzip-compressed XML")
    return data


def parse_log(data: bytes) -> ET.Element:
    """
    The root element of an mjlog document.

    :raises LogSkipped: ``CORRUPT`` for malformed XML, ``NOT_A_LOG`` for XML that is not an mjlog
    """
    try:
        root = ET.fromstring(data)
    except ET.ParseError as err:
        raise LogSkipped(SkipReason.CORRUPT, f"XML parse error: {err}") from None
    if root.tag != "mjloggm":
        raise LogSkipped(SkipReason.NOT_A_LOG, f"XML root is <{root.tag}>, expected <mjloggm>")
    return root


def rules_of(root: ET.Element) -> GameRules:
    """
    The rule set of a parsed log.

    :raises LogSkipped: ``CORRUPT`` when ``<GO type=...>`` is missing or not an integer
    """
    go = root.find("GO")
    if go is None or go.get("type") is None:
        raise LogSkipped(SkipReason.CORRUPT, "no <GO type=...> element, so the rule set is unknown")
    try:
        return GameRules(int(str(go.get("type"))))
    except ValueError:
        raise LogSkipped(SkipReason.CORRUPT, f"<GO type={go.get('type')!r}> is not an integer") from None


def _identity(elements: Iterable[ET.Element]) -> str:
    """SHA-1 of ``elements`` and everything inside them, in document order, each as its tag and its sorted attributes."""
    digest = hashlib.sha1()
    for top in elements:
        for element in top.iter():
            digest.update(element.tag.encode())
            for name, value in sorted(element.attrib.items()):
                digest.update(b"\x00" + name.encode() + b"=" + value.encode())
            digest.update(b"\x01")
    return digest.hexdigest()


def game_identity(root: ET.Element) -> str:
    """
    The identity of a parsed game: SHA-1 of its elements in document order, each as its tag and
    its attributes sorted by name. Text, whitespace, comments, the XML declaration, the encoding
    and the compression do not count, so two copies of one game have one identity.

    :param root: the parsed ``<mjloggm>`` element
    :return: 40 hex digits
    """
    return _identity([root])


def hand_identities(root: ET.Element) -> list[str]:
    """
    The identity of each hand of a parsed game: SHA-1 of its elements (from its ``<INIT>``, which
    holds the wall's seed, the scores and the dealt tiles, to the next one), as :func:`game_identity`
    reads them. A copy of a game cut between hands, or holding some of its hands, shares their
    identities, so the dataset builder can tell it is a part of that game.

    :param root: the parsed ``<mjloggm>`` element
    :return: one 40-hex-digit identity per hand, in order
    """
    return [_identity(hand) for hand in _hands_of(root)[1]]


@dataclass
class ReplayedGame:
    """
    One replayed log.

    :param records: its transitions
    :param sha1: SHA-1 of the decompressed file (identifies the file's bytes)
    :param rules: its rule set
    :param decision_points: selections the replayer made for a player (all of them)
    :param choice_points: those where pymahjong offered more than one option
    :param game_id: the game's identity (:func:`game_identity`): duplicates and the train /
        validation split are decided by it
    """

    records: GameRecords
    sha1: str
    rules: GameRules
    decision_points: int
    choice_points: int
    game_id: str = ""


class _Session:
    """State shared by the hooked replayers of one log (pymahjong makes a new one per hand)."""

    def __init__(self) -> None:
        self.recorder = GameRecorder()
        self.current: _RecordingReplayer | None = None
        self.hands = 0
        self.placeholders = 0
        self.decision_points = 0
        self.choice_points = 0
        self.buffer = np.zeros((A.N_EXECUTOR_PLANES + A.N_ORACLE_PLANES, A.N_TILE_TYPES), dtype=np.int8)
        self.mask = np.zeros(A.N_ACTIONS, dtype=np.int8)

    def begin_hand(self, replayer: _RecordingReplayer) -> None:
        if self.placeholders > 0:  # a hand already recorded, replayed again only to advance the wall generator
            self.placeholders -= 1
            replayer.placeholder = True
            return
        self.close_hand()
        self.current = replayer

    def close_hand(self) -> None:
        replayer = self.current
        if replayer is None:
            return
        self.current = None
        if int(replayer.get_phase()) != int(mp.PhaseEnum.GAME_OVER):
            raise LogSkipped(SkipReason.REPLAY_MISMATCH, f"hand {self.hands} did not end in the engine")
        end = np.asarray(list(replayer.get_result().score), dtype=np.float64)
        self.recorder.end_hand(end - replayer.start_scores)
        self.hands += 1

    def observe(self, table: Any, player: int, riichi_tile: int | None) -> tuple[np.ndarray, np.ndarray]:
        self.buffer.fill(0)
        mp.encv1_encode_table(table, player, True, self.buffer)
        if riichi_tile is not None:
            mp.encv1_encode_table_riichi_step2(table, riichi_tile, self.buffer)
        obs = self.buffer.astype(bool)
        return obs[: A.N_EXECUTOR_PLANES], obs[A.N_EXECUTOR_PLANES :]

    def decisions_of(
        self, replayer: _RecordingReplayer, selection: int
    ) -> list[tuple[int, np.ndarray, np.ndarray, np.ndarray, int]]:
        """The records that the selection about to be made produces (empty when no one has a choice)."""
        phase = int(replayer.get_phase())
        table = replayer.table
        options = replayer.get_self_actions() if phase <= int(mp.PhaseEnum.P4_ACTION) else replayer.get_response_actions()
        if not 0 <= selection < len(options):
            return []  # the engine refuses it; pymahjong's checker reports the failure
        player = int(table.who_make_selection())
        self.mask.fill(0)
        mp.encv1_encode_action(table, player, self.mask)
        legal = self.mask.astype(bool)
        riichi_possible = bool(legal[A.RIICHI])
        legal[[A.RIICHI, A.PASS_RIICHI]] = False  # as MahjongEnv: riichi is decided in a second step
        option = options[selection]
        action, tile = _map_option(option, table, self.hands)
        if not legal[action]:
            raise LogSkipped(
                SkipReason.REPLAY_MISMATCH,
                f"hand {self.hands}: the log's {option.to_string()} is action {action}, not legal in the 54-action "
                f"layout (legal: {np.flatnonzero(legal).tolist()})",
            )
        out = []
        if legal.sum() > 1:
            executor, oracle = self.observe(table, player, None)
            out.append((player, executor, oracle, legal, action))
        is_riichi = option.action == mp.BaseAction.Riichi
        if tile is not None and (riichi_possible or is_riichi):
            riichi_tiles = {int(t) for t in mp.encv1_get_riichi_tiles(table)}
            if tile in riichi_tiles:
                step2 = np.zeros(A.N_ACTIONS, dtype=bool)
                step2[[A.RIICHI, A.PASS_RIICHI]] = True
                executor, oracle = self.observe(table, player, tile)
                out.append((player, executor, oracle, step2, A.RIICHI if is_riichi else A.PASS_RIICHI))
            elif is_riichi:
                raise LogSkipped(
                    SkipReason.REPLAY_MISMATCH,
                    f"hand {self.hands}: riichi discarding tile {tile}, which the engine does not list as a riichi tile",
                )
        return out


def _map_option(option: Any, table: Any, hand: int) -> tuple[int, int | None]:
    """The 54-layout action of a pymahjong option, and the discarded tile type for discards / riichi."""
    kind = option.action
    tiles = list(option.correspond_tiles)
    BA = mp.BaseAction
    if kind in (BA.Discard, BA.Riichi):
        tile = tiles[0]
        return A.discard_action(int(tile.tile), bool(tile.red_dora)), int(tile.tile)
    red = any(bool(t.red_dora) for t in tiles)
    if kind == BA.Chi:
        called = int(table.get_selected_action_tile().tile)
        own = [int(t.tile) for t in tiles]
        if called < min(own):
            base = A.CHI_LEFT
        elif called > max(own):
            base = A.CHI_RIGHT
        else:
            base = A.CHI_MIDDLE
        return base + (A.CHI_LEFT_RED - A.CHI_LEFT if red else 0), None
    simple = {
        BA.Pon: A.PON_RED if red else A.PON,
        BA.AnKan: A.ANKAN,
        BA.Kan: A.MINKAN,
        BA.KaKan: A.KAKAN,
        BA.Ron: A.RON,
        BA.ChanKan: A.RON,
        BA.ChanAnKan: A.RON,
        BA.Tsumo: A.TSUMO,
        BA.Kyushukyuhai: A.KYUSHUKYUHAI,
        BA.Pass: A.PASS_RESPONSE,
    }
    if kind not in simple:
        raise LogSkipped(SkipReason.REPLAY_MISMATCH, f"hand {hand}: option {option.to_string()} has no 54-action counterpart")
    return simple[kind], None


class _RecordingReplayer(mp.PaipuReplayer):  # type: ignore[misc]
    """pymahjong's replayer that reports every selection to a :class:`_Session` before making it."""

    def __init__(self, session: _Session) -> None:
        super().__init__()
        self.session = session
        self.start_scores = np.zeros(4)
        self.placeholder = False

    def init(self, yama: Any, scores: Any, kyoutaku: int, honba: int, game_wind: int, oya: int) -> None:
        self.session.begin_hand(self)
        self.start_scores = np.asarray(list(scores), dtype=np.float64)
        super().init(yama, scores, kyoutaku, honba, game_wind, oya)

    def make_selection(self, selection: int) -> bool:
        pending = []
        phase = int(self.get_phase())
        if self.placeholder:
            return bool(super().make_selection(selection))
        if phase < int(mp.PhaseEnum.GAME_OVER):
            n_options = len(self.get_self_actions() if phase <= int(mp.PhaseEnum.P4_ACTION) else self.get_response_actions())
            pending = self.session.decisions_of(self, selection)
        ok = bool(super().make_selection(selection))
        if ok and phase < int(mp.PhaseEnum.GAME_OVER):
            self.session.decision_points += 1
            self.session.choice_points += int(n_options > 1)
            for player, executor, oracle, mask, action in pending:
                self.session.recorder.add(player, executor, oracle, mask, action)
        return ok


@contextlib.contextmanager
def _hooked(session: _Session) -> Iterator[None]:
    """Make pymahjong's checker build :class:`_RecordingReplayer` objects, for the duration of one replay."""
    original = tenhou_paipu_check.mp
    proxy = types.SimpleNamespace(**{name: getattr(original, name) for name in dir(original) if not name.startswith("__")})
    proxy.PaipuReplayer = lambda: _RecordingReplayer(session)
    tenhou_paipu_check.mp = proxy  # type: ignore[assignment]
    try:
        yield
    finally:
        tenhou_paipu_check.mp = original


def replay_log(path: str | os.PathLike[str], max_bytes: int = DEFAULT_MAX_LOG_BYTES) -> ReplayedGame:
    """
    Read, check and replay one Tenhou log.

    :param path: an mjlog file, plain XML or gzip, any name
    :param max_bytes: the largest log read (file and decompressed content)
    :return: the game's transitions and counts
    :raises LogSkipped: when the file cannot be used (see :class:`SkipReason`)
    """
    data = read_log_bytes(path, max_bytes)
    sha1 = hashlib.sha1(data).hexdigest()
    root = parse_log(data)
    game_id = game_identity(root)  # before the replay edits the GO element
    rules = rules_of(root)
    rules.check_supported()
    n_init = len(root.findall("INIT"))
    if n_init == 0:
        raise LogSkipped(SkipReason.NO_HANDS, "the log has no <INIT> element (no hand was played)")
    go = root.find("GO")
    assert go is not None
    go.set("type", str(rules.replayer_type()))
    session = _Session()
    first = 0
    while session.hands < n_init:
        # pymahjong's checker stops reading a log after a double ron; go on from the next hand
        # with a log whose earlier hands are bare <INIT> elements (they only advance the wall generator)
        if first > 0 and not _ends_with_double_ron(root, first - 1):
            raise LogSkipped(SkipReason.REPLAY_MISMATCH, f"the replayer stopped after hand {first - 1} of {n_init}")
        session.placeholders = first
        _run_checker(_log_from_hand(root, first), session)
        if session.hands <= first:
            raise LogSkipped(SkipReason.REPLAY_MISMATCH, f"the replayer played no hand from hand {first} on")
        first = session.hands
    return ReplayedGame(
        records=session.recorder.finish(),
        sha1=sha1,
        rules=rules,
        decision_points=session.decision_points,
        choice_points=session.choice_points,
        game_id=game_id,
    )


def _hands_of(root: ET.Element) -> tuple[list[ET.Element], list[list[ET.Element]]]:
    """The elements before the first hand, and each hand's elements (from its <INIT>)."""
    header: list[ET.Element] = []
    hands: list[list[ET.Element]] = []
    for child in root:
        if child.tag == "INIT":
            hands.append([child])
        elif hands:
            hands[-1].append(child)
        else:
            header.append(child)
    return header, hands


def _ends_with_double_ron(root: ET.Element, hand: int) -> bool:
    tags = [child.tag for child in _hands_of(root)[1][hand]]
    return any(a == b == "AGARI" for a, b in itertools.pairwise(tags))


def _log_from_hand(root: ET.Element, first: int) -> bytes:
    """The log with hands before ``first`` reduced to their <INIT> element."""
    if first == 0:
        return ET.tostring(root)
    header, hands = _hands_of(root)
    out = ET.Element(root.tag, root.attrib)
    out.extend(header)
    out.extend(hand[0] for hand in hands[:first])
    for hand in hands[first:]:
        out.extend(hand)
    return ET.tostring(out)


def _run_checker(data: bytes, session: _Session) -> None:
    """Replay ``data`` with pymahjong's checker, the replayer hooked into ``session``."""
    with tempfile.TemporaryDirectory(prefix="sb3_vlog_mjlog_") as tmp:
        Path(tmp, "game.txt").write_bytes(data)
        try:
            with _hooked(session):
                tenhou_paipu_check.PaipuReplay().paipu_replay_1("game.txt", tmp)
            session.close_hand()
        except LogSkipped:
            raise
        except tenhou_paipu_check.MahjongException as err:
            raise LogSkipped(SkipReason.REPLAY_MISMATCH, f"pymahjong's checker: {err}") from None
        except Exception as err:  # malformed attributes, unknown elements, engine errors
            raise LogSkipped(SkipReason.CORRUPT, f"replay failed: {type(err).__name__}: {err}") from None
