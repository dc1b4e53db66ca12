# Lockstep: a run of consecutive per-step messages of one topic, sent as one sample (issue 13).
#
# The lockstep graph's per-step topics (Attitude, PlantTruth, Estimate, FsmCommand, FsmState) travel as
# blocks on <topic>/block: a node publishes, at the end of each callback, every step it computed in it.
# Each carried message is the complete CDR serialisation (encapsulation header included) that would have
# been published on `topic` alone; the recorder records each on `topic`, so a bag does not change.
#
# header.stamp    simulated time of the first carried step
std_msgs/Header header
string topic                    # [-] canonical topic of the carried messages, e.g. /fgs/plant/truth
uint64 first_step               # [-] step index of the first carried message (the rest follow, one per step)
uint32[] sizes                  # [bytes] CDR size of each carried message, in step order
uint8[] data                    # [-] the carried messages' CDR bytes, concatenated in step order
