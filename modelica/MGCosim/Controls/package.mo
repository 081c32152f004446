within MGCosim;
package Controls "The Supervisor's controls: centre-of-inertia frequency (13), SFC (22)-(23), FFC filters (28)-(29)"
end Controls;
