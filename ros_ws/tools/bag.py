"""rosbag2 recordings in MCAP storage, written and read without rosbag2 itself.

A recording is a directory holding ``<name>_0.mcap`` and ``metadata.yaml``, as ``ros2 bag
record -s mcap`` makes it (metadata version 9, Jazzy), so ``ros2 bag info`` / ``play`` and
Foxglove open it:

* MCAP profile ``ros2``; one schema per message type (encoding ``ros2msg``, the complete
  definition text of :func:`tools.msgdefs.message_definition`); one channel per topic
  (message encoding ``cdr``, metadata ``offered_qos_profiles`` and ``topic_type_hash``);
  messages are the CDR bytes of ``rclpy.serialization.serialize_message`` (or of a raw
  subscription), log time = receive time, publish time = the header stamp where known (ns).
* Chunks are LZ4-compressed by default (the rendered images shrink several times).
* At close an MCAP metadata record ``rosbag2`` repeats the bag metadata, as rosbag2 does.
"""

from pathlib import Path
import threading

from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer
import yaml

from .msgdefs import message_class, message_definition, type_hash, type_name_of

__all__ = ['BagWriter', 'qos_profiles_yaml', 'read_bag', 'bag_topics', 'mcap_file']

_INFINITE = {'sec': 9223372036, 'nsec': 854775807}
_HISTORY = {0: 'system_default', 1: 'keep_last', 2: 'keep_all', 3: 'unknown'}
_RELIABILITY = {0: 'system_default', 1: 'reliable', 2: 'best_effort', 3: 'unknown',
                4: 'best_available'}
_DURABILITY = {0: 'system_default', 1: 'transient_local', 2: 'volatile', 3: 'unknown',
               4: 'best_available'}
_LIVELINESS = {0: 'system_default', 1: 'automatic', 2: 'manual_by_node', 3: 'manual_by_topic',
               4: 'unknown', 5: 'best_available'}


def _duration(value):
    ns = int(getattr(value, 'nanoseconds', value) or 0)
    if ns <= 0 or ns >= 2**63 - 1:
        return dict(_INFINITE)
    return {'sec': ns // 1_000_000_000, 'nsec': ns % 1_000_000_000}


def _qos_dict(qos):
    """One rclpy QoSProfile as rosbag2 (metadata version 9) writes it."""
    if qos is None:
        return {'history': 'keep_last', 'depth': 10, 'reliability': 'reliable',
                'durability': 'volatile', 'deadline': dict(_INFINITE),
                'lifespan': dict(_INFINITE), 'liveliness': 'automatic',
                'liveliness_lease_duration': dict(_INFINITE),
                'avoid_ros_namespace_conventions': False}
    return {
        'history': _HISTORY.get(int(qos.history), 'unknown'),
        'depth': int(qos.depth),
        'reliability': _RELIABILITY.get(int(qos.reliability), 'unknown'),
        'durability': _DURABILITY.get(int(qos.durability), 'unknown'),
        'deadline': _duration(qos.deadline),
        'lifespan': _duration(qos.lifespan),
        'liveliness': _LIVELINESS.get(int(qos.liveliness), 'unknown'),
        'liveliness_lease_duration': _duration(qos.liveliness_lease_duration),
        'avoid_ros_namespace_conventions': bool(qos.avoid_ros_namespace_conventions),
    }


def qos_profiles_yaml(profiles):
    """The ``offered_qos_profiles`` list (of rclpy QoSProfile, or None for reliable depth 10)."""
    return [_qos_dict(q) for q in (profiles or [None])]


def mcap_file(bag_dir):
    """The MCAP file of a recording directory (or the path itself if it is a file)."""
    bag_dir = Path(bag_dir)
    if bag_dir.is_file():
        return bag_dir
    files = sorted(bag_dir.glob('*.mcap'))
    if not files:
        raise FileNotFoundError(f'no .mcap file in {bag_dir}')
    return files[0]


class BagWriter:
    """Write a rosbag2 MCAP recording into the directory ``path`` (created; must not exist).

    Thread-safe: :meth:`write` may be called from any callback thread.
    """

    def __init__(self, path, compression='lz4', chunk_size=4 * 1024 * 1024):
        self.path = Path(path)
        if self.path.exists() and any(self.path.iterdir()):
            raise FileExistsError(f'{self.path} exists and is not empty')
        self.path.mkdir(parents=True, exist_ok=True)
        self.file_name = f'{self.path.name}_0.mcap'
        self._stream = open(self.path / self.file_name, 'wb')
        comp = {'lz4': CompressionType.LZ4, 'zstd': CompressionType.ZSTD,
                'none': CompressionType.NONE}[compression]
        self._writer = Writer(self._stream, chunk_size=chunk_size, compression=comp)
        self._writer.start(profile='ros2', library='active_vision_head tools.bag')
        self._schemas = {}
        self._topics = {}       # name -> dict(channel, type, qos, count)
        self._lock = threading.Lock()
        self._start = None
        self._end = None
        self._count = 0
        self.closed = False

    def add_topic(self, name, type_name, qos_profiles=None):
        """Declare a topic (``/name`` and ``pkg/msg/Type``) before writing to it; idempotent."""
        if not name.startswith('/'):
            name = '/' + name
        with self._lock:
            if name in self._topics:
                return name
            if type_name not in self._schemas:
                self._schemas[type_name] = self._writer.register_schema(
                    name=type_name, encoding='ros2msg',
                    data=message_definition(type_name).encode())
            qos = qos_profiles_yaml(qos_profiles)
            channel = self._writer.register_channel(
                topic=name, message_encoding='cdr', schema_id=self._schemas[type_name],
                metadata={'offered_qos_profiles': yaml.safe_dump(qos, sort_keys=False),
                          'topic_type_hash': type_hash(type_name)})
            self._topics[name] = {'channel': channel, 'type': type_name, 'qos': qos,
                                  'count': 0}
        return name

    def write(self, topic, data, log_time_ns, publish_time_ns=None):
        """Append one serialized (CDR) message of a declared topic, times in ns."""
        if not topic.startswith('/'):
            topic = '/' + topic
        log_time_ns = int(log_time_ns)
        with self._lock:
            if self.closed:
                return
            info = self._topics[topic]
            self._writer.add_message(
                channel_id=info['channel'], log_time=log_time_ns, data=bytes(data),
                publish_time=int(log_time_ns if publish_time_ns is None else publish_time_ns),
                sequence=info['count'])
            info['count'] += 1
            self._count += 1
            self._start = log_time_ns if self._start is None else min(self._start, log_time_ns)
            self._end = log_time_ns if self._end is None else max(self._end, log_time_ns)

    def write_message(self, topic, msg, log_time_ns, publish_time_ns=None, qos_profiles=None):
        """Serialize ``msg`` and write it, declaring the topic on first use."""
        from rclpy.serialization import serialize_message
        topic = self.add_topic(topic, type_name_of(msg), qos_profiles)
        self.write(topic, serialize_message(msg), log_time_ns, publish_time_ns)

    @property
    def message_count(self):
        """Messages written so far."""
        return self._count

    def metadata(self):
        """The bag metadata (the content of ``rosbag2_bagfile_information``)."""
        start = self._start or 0
        duration = (self._end - self._start) if self._start is not None else 0
        topics = [{'topic_metadata': {'name': name, 'type': t['type'],
                                      'serialization_format': 'cdr',
                                      'offered_qos_profiles': t['qos'],
                                      'type_description_hash': type_hash(t['type'])},
                   'message_count': t['count']} for name, t in self._topics.items()]
        return {
            'version': 9,
            'storage_identifier': 'mcap',
            'duration': {'nanoseconds': duration},
            'starting_time': {'nanoseconds_since_epoch': start},
            'message_count': self._count,
            'topics_with_message_count': topics,
            'compression_format': '',
            'compression_mode': '',
            'relative_file_paths': [self.file_name],
            'files': [{'path': self.file_name,
                       'starting_time': {'nanoseconds_since_epoch': start},
                       'duration': {'nanoseconds': duration},
                       'message_count': self._count}],
            'custom_data': None,
            'ros_distro': 'jazzy',
        }

    def close(self):
        """Finish the MCAP file (summary, indexes) and write ``metadata.yaml``."""
        with self._lock:
            if self.closed:
                return
            self.closed = True
            meta = self.metadata()
            self._writer.add_metadata('rosbag2', {
                'serialized_metadata': yaml.safe_dump(meta, sort_keys=False)})
            self._writer.finish()
            self._stream.close()
        (self.path / 'metadata.yaml').write_text(yaml.safe_dump(
            {'rosbag2_bagfile_information': meta}, sort_keys=False))

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def bag_topics(bag_dir):
    """``{topic: (type, message count)}`` from the MCAP summary of a recording."""
    with open(mcap_file(bag_dir), 'rb') as f:
        summary = make_reader(f).get_summary()
    counts = summary.statistics.channel_message_counts if summary.statistics else {}
    return {ch.topic: (summary.schemas[ch.schema_id].name, counts.get(ch.id, 0))
            for ch in summary.channels.values()}


def read_bag(bag_dir, topics=None, deserialize=True):
    """Yield ``(topic, message, log_time_ns)`` in log-time order (``topics``: a filter).

    Messages are deserialized with the installed Python types (``deserialize=False`` yields the
    CDR bytes).
    """
    from rclpy.serialization import deserialize_message
    wanted = None if topics is None else {t if t.startswith('/') else '/' + t for t in topics}
    classes = {}
    with open(mcap_file(bag_dir), 'rb') as f:
        reader = make_reader(f)
        for schema, channel, message in reader.iter_messages(
                topics=sorted(wanted) if wanted is not None else None, log_time_order=True):
            if not deserialize:
                yield channel.topic, message.data, message.log_time
                continue
            cls = classes.get(schema.name)
            if cls is None:
                cls = classes[schema.name] = message_class(schema.name)
            yield channel.topic, deserialize_message(message.data, cls), message.log_time
