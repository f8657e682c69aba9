# The faults the injector currently holds (published latched, transient local).
std_msgs/Header header
FaultSpec[] faults
