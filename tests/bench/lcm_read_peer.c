/*
 * lcm_read_peer.c — the peer of aidnav-smooth in bench-smooth (issue 17):
 * what a user would write instead of it to merely read a log, liblcm's
 * lcm_eventlog_read_next_event in a loop and the lcm-gen C decoders for
 * the five input channels (ATTITUDE, DEPTH, DVL, HEADING, POSITION_FIX),
 * every other channel read and skipped.  No smoothing, no output.
 *
 * Prints "events N decoded D checksum C" on stdout; the checksum (a sum
 * over every decoded utime and field) keeps the decoding from being
 * optimised away and lets the bench check that the peer decoded the same
 * messages aidnav-smooth used.
 *
 * usage: lcm_read_peer LOG...     exit status 0, or 1 when a log cannot
 * be opened or a message of an input channel does not decode.
 */
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include <lcm/eventlog.h>

#include "aidnav_attitude_t.h"
#include "aidnav_depth_t.h"
#include "aidnav_dvl_t.h"
#include "aidnav_heading_t.h"
#include "aidnav_position_fix_t.h"

int main(int argc, char **argv)
{
    unsigned long long events = 0, decoded = 0;
    double sum = 0.0;
    if (argc < 2) {
        fprintf(stderr, "usage: lcm_read_peer LOG...\n");
        return 1;
    }
    for (int a = 1; a < argc; a++) {
        lcm_eventlog_t *log = lcm_eventlog_create(argv[a], "r");
        if (!log) {
            fprintf(stderr, "lcm_read_peer: %s: cannot open\n", argv[a]);
            return 1;
        }
        lcm_eventlog_event_t *ev;
        while ((ev = lcm_eventlog_read_next_event(log)) != NULL) {
            int r = 0;
            events++;
            if (strcmp(ev->channel, "ATTITUDE") == 0) {
                aidnav_attitude_t m;
                r = aidnav_attitude_t_decode(ev->data, 0, ev->datalen, &m);
                sum += (double)m.utime + m.roll_rad + m.pitch_rad + m.rate_rad_s[0] +
                       m.rate_rad_s[1] + m.rate_rad_s[2];
                decoded++;
            } else if (strcmp(ev->channel, "DEPTH") == 0) {
                aidnav_depth_t m;
                r = aidnav_depth_t_decode(ev->data, 0, ev->datalen, &m);
                sum += (double)m.utime + m.depth_m;
                decoded++;
            } else if (strcmp(ev->channel, "DVL") == 0) {
                aidnav_dvl_t m;
                r = aidnav_dvl_t_decode(ev->data, 0, ev->datalen, &m);
                sum += (double)m.utime + m.velocity_m_s[0] + m.velocity_m_s[1] +
                       m.velocity_m_s[2] + m.bottom_lock;
                decoded++;
            } else if (strcmp(ev->channel, "HEADING") == 0) {
                aidnav_heading_t m;
                r = aidnav_heading_t_decode(ev->data, 0, ev->datalen, &m);
                sum += (double)m.utime + m.heading_rad;
                decoded++;
            } else if (strcmp(ev->channel, "POSITION_FIX") == 0) {
                aidnav_position_fix_t m;
                r = aidnav_position_fix_t_decode(ev->data, 0, ev->datalen, &m);
                sum += (double)m.utime + m.latitude_deg + m.longitude_deg + m.depth_m +
                       m.slant_range_m + m.sigma_north_m + m.sigma_east_m;
                decoded++;
            }
            if (r < 0) {
                fprintf(stderr, "lcm_read_peer: %s: event %lld on %s does not decode\n", argv[a],
                        (long long)ev->eventnum, ev->channel);
                return 1;
            }
            lcm_eventlog_free_event(ev);
        }
        lcm_eventlog_destroy(log);
    }
    printf("events %llu decoded %llu checksum %.17g\n", events, decoded, sum);
    return 0;
}
