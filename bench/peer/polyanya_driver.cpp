// Times the published C++ Polyanya (Cui, Harabor, Grastien, IJCAI 2017) for bench/peer_polyanya.py.
//
// Our own driver: it links against the peer's sources (search/, structs/, helpers/ of its
// checkout; see bench/peer_polyanya.py for the build) and copies none of them.
//
// usage: polyanya_driver MESH QUERIES
//   MESH     a Polyanya mesh, format version 2 (loaded once, not timed)
//   QUERIES  one query a line: "sx sy gx gy" in the mesh's coordinates
// Then reads commands from stdin, one a line: "i budget_us min_reps max_reps". For each it
// runs query i at least min_reps times and until budget_us microseconds are spent (at most
// max_reps), timing each search() call alone with steady_clock, and prints one line:
//   "i median_us reps length"      (length -1: no path)
// flushed at once, so the caller can alternate with its own runs. EOF ends it.
#include "mesh.h"
#include "point.h"
#include "searchinstance.h"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <string>
#include <vector>

int main(int argc, char* argv[])
{
    if (argc != 3)
    {
        std::cerr << "usage: " << argv[0] << " MESH QUERIES" << std::endl;
        return 2;
    }
    std::ifstream meshfile(argv[1]);
    if (!meshfile)
    {
        std::cerr << "cannot open mesh " << argv[1] << std::endl;
        return 2;
    }
    polyanya::Mesh mesh(meshfile);
    std::ifstream qfile(argv[2]);
    std::vector<polyanya::Point> starts, goals;
    double sx, sy, gx, gy;
    while (qfile >> sx >> sy >> gx >> gy)
    {
        starts.push_back({sx, sy});
        goals.push_back({gx, gy});
    }
    polyanya::SearchInstance si(&mesh);
    std::printf("ready %zu\n", starts.size());
    std::fflush(stdout);

    long i;
    double budget_us;
    long min_reps, max_reps;
    std::vector<double> times;
    while (std::cin >> i >> budget_us >> min_reps >> max_reps)
    {
        if (i < 0 || i >= (long) starts.size())
        {
            std::cerr << "no query " << i << std::endl;
            return 2;
        }
        times.clear();
        double spent = 0.0, length = -1.0;
        while ((long) times.size() < min_reps || (spent < budget_us && (long) times.size() < max_reps))
        {
            si.set_start_goal(starts[i], goals[i]);
            const auto t0 = std::chrono::steady_clock::now();
            const bool found = si.search();
            const auto t1 = std::chrono::steady_clock::now();
            const double us = std::chrono::duration<double, std::micro>(t1 - t0).count();
            times.push_back(us);
            spent += us;
            length = found ? si.get_cost() : -1.0;
        }
        std::sort(times.begin(), times.end());
        const size_t n = times.size();
        const double median = n % 2 ? times[n / 2] : 0.5 * (times[n / 2 - 1] + times[n / 2]);
        std::printf("%ld %.3f %zu %.17g\n", i, median, n, length);
        std::fflush(stdout);
    }
    return 0;
}
