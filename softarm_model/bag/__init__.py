"""
Bag I/O: rosbag2 MCAP directories <-> ``Recording`` arrays (the shell around analysis/).

``read_recording`` and ``write_recording`` are the entry points; ``storage`` handles MCAP and
metadata.yaml, ``cdr`` the message bytes, ``msgdefs`` the installed message definitions.
"""
from softarm_model.bag.recording_io import (prediction_topics, read_recording,
                                            recording_topics, write_recording)
from softarm_model.bag.storage import read_bag, Topic, write_bag

__all__ = ['prediction_topics', 'read_bag', 'read_recording', 'recording_topics', 'Topic',
           'write_bag', 'write_recording']
