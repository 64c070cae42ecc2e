# Progress and outcome of the current grasp episode. Published on /episode_status every control step.

std_msgs/Header header               # stamp = sim time of the state it describes
uint32 episode_id                    # increments on every reset
uint32 step                          # control step index within the episode
string object_name                   # target object of the episode
uint8 intention                      # GraspIntention.USE or GraspIntention.HANDOFF
float64 lift_height_m                # object height above its resting height (m)
float64 distance_to_target_m         # grasp point (mean of thumb, index, middle tips) to the intent's target (m)
float64 distance_to_other_target_m   # grasp point to the other intent's target (m)
bool lifted                          # object raised past the lift threshold and touching the hand
bool done                            # episode over (time limit, or a diverged simulation)
bool success                         # lifted and held over the last 0.5 s of the episode (valid when done)
